// CRC-32/IEEE 802.3 (zlib.crc32), PROTOCOL §2.1. Check value crc32("123456789") = 0xCBF43926.
#pragma once

#include <cstddef>
#include <cstdint>

namespace rfpt_fw {

/// Continue a CRC-32 over `n` bytes; start with `crc = 0` (like zlib.crc32(data, crc)).
std::uint32_t crc32_update(std::uint32_t crc, const std::uint8_t* data, std::size_t n);

/// CRC-32 of `n` bytes.
inline std::uint32_t crc32(const std::uint8_t* data, std::size_t n) {
  return crc32_update(0, data, n);
}

}  // namespace rfpt_fw
