// Table-driven CRC-32 (reflected polynomial 0xEDB88320), PROTOCOL §2.1.
#include "rfpt_fw/crc32.hpp"

namespace rfpt_fw {
namespace {

struct Crc32Table {
  std::uint32_t v[256];
  constexpr Crc32Table() : v() {
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) {
        c = (c & 1u) ? (0xEDB88320u ^ (c >> 1)) : (c >> 1);
      }
      v[i] = c;
    }
  }
};

constexpr Crc32Table kTable{};  // computed at compile time, 1 KiB of const data

}  // namespace

std::uint32_t crc32_update(std::uint32_t crc, const std::uint8_t* data, std::size_t n) {
  std::uint32_t c = crc ^ 0xFFFFFFFFu;
  for (std::size_t i = 0; i < n; ++i) {
    c = kTable.v[(c ^ data[i]) & 0xFFu] ^ (c >> 8);
  }
  return c ^ 0xFFFFFFFFu;
}

}  // namespace rfpt_fw
