// COBS encode/decode, PROTOCOL §2 (classic Cheshire-Baker variant).
#include "rfpt_fw/cobs.hpp"

namespace rfpt_fw {

std::size_t cobs_encode(const std::uint8_t* in, std::size_t n, std::uint8_t* out,
                        std::size_t cap) {
  if (cap < cobs_max_encoded_size(n)) {
    return 0;
  }
  std::size_t code_idx = 0;  // where the current block's code byte goes
  std::size_t w = 1;
  std::uint8_t code = 1;  // 1 + number of data bytes in the current block
  for (std::size_t r = 0; r < n; ++r) {
    if (in[r] == 0) {
      out[code_idx] = code;
      code = 1;
      code_idx = w++;
    } else {
      out[w++] = in[r];
      ++code;
      if (code == 0xFF) {  // full block of 254 data bytes, no implied zero
        out[code_idx] = code;
        code = 1;
        if (r + 1 == n) {
          return w;  // input ends with a full block: no empty trailing block (classic COBS)
        }
        code_idx = w++;
      }
    }
  }
  out[code_idx] = code;
  return w;
}

bool cobs_decode(const std::uint8_t* in, std::size_t n, std::uint8_t* out, std::size_t cap,
                 std::size_t* out_len) {
  std::size_t r = 0;
  std::size_t w = 0;
  while (r < n) {
    const std::uint8_t code = in[r++];
    if (code == 0) {
      return false;
    }
    const std::size_t len = static_cast<std::size_t>(code) - 1;
    if (len > n - r || len > cap - w) {
      return false;
    }
    for (std::size_t i = 0; i < len; ++i) {
      const std::uint8_t b = in[r++];
      if (b == 0) {
        return false;
      }
      out[w++] = b;
    }
    if (code != 0xFF && r < n) {  // implied zero between blocks
      if (w >= cap) {
        return false;
      }
      out[w++] = 0;
    }
  }
  *out_len = w;
  return true;
}

}  // namespace rfpt_fw
