// CRC-32 (IEEE 802.3, the polynomial of zlib, PNG and gzip: reflected 0xEDB88320, init and final
// xor 0xFFFFFFFF). The .mopt weight checksum: the exporter computes it with Python's zlib.crc32,
// so both sides agree bit for bit without a shared library. It detects every burst error of up to
// 32 bits and misses random corruption with probability 2^-32; it is not a cryptographic hash.
#pragma once

#include <cstddef>
#include <cstdint>

namespace mopt::util {

// crc32(data) when `crc` is 0; pass a previous result to continue over more bytes.
uint32_t crc32(const void* data, size_t size, uint32_t crc = 0);

}  // namespace mopt::util
