// COBS (Consistent Overhead Byte Stuffing), PROTOCOL §1-§2.
#pragma once

#include <cstddef>
#include <cstdint>

namespace rfpt_fw {

/// Worst-case COBS-encoded size of `n` input bytes (without the 0x00 delimiter).
constexpr std::size_t cobs_max_encoded_size(std::size_t n) { return n + n / 254 + 1; }

/// Encode `n` bytes of `in` into `out` (no delimiter appended).
/// Returns the encoded length, or 0 if `cap` is too small.
std::size_t cobs_encode(const std::uint8_t* in, std::size_t n, std::uint8_t* out, std::size_t cap);

/// Decode `n` COBS bytes (without delimiter) into `out`.
/// Returns false on a malformed input (a 0x00 byte, a block running past the end) or if `cap`
/// is too small; `*out_len` is then unspecified.
bool cobs_decode(const std::uint8_t* in, std::size_t n, std::uint8_t* out, std::size_t cap,
                 std::size_t* out_len);

}  // namespace rfpt_fw
