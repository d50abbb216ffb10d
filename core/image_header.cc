#include "core/image_header.h"

#include <cstdint>

namespace exo::core {
namespace {

uint32_t Big32(std::string_view b, size_t at) {
  return (uint32_t{static_cast<uint8_t>(b[at])} << 24) |
         (uint32_t{static_cast<uint8_t>(b[at + 1])} << 16) |
         (uint32_t{static_cast<uint8_t>(b[at + 2])} << 8) |
         uint32_t{static_cast<uint8_t>(b[at + 3])};
}

uint32_t Big16(std::string_view b, size_t at) {
  return (uint32_t{static_cast<uint8_t>(b[at])} << 8) | uint32_t{static_cast<uint8_t>(b[at + 1])};
}

StatusOr<ImageHeader> ReadPng(std::string_view b, const std::string& what) {
  // Signature (8), then the IHDR chunk: length (4), "IHDR", width, height, depth, colour type.
  if (b.size() < 8 + 8 + 13 || b.substr(12, 4) != "IHDR") {
    return InvalidArgumentError(what + ": truncated PNG header");
  }
  ImageHeader h;
  h.format = "png";
  const uint32_t width = Big32(b, 16), height = Big32(b, 20);
  if (width == 0 || height == 0 || width > 0x7fffffffu || height > 0x7fffffffu) {
    return InvalidArgumentError(what + ": PNG declares an impossible size");
  }
  h.width = static_cast<int>(width);
  h.height = static_cast<int>(height);
  h.bit_depth = static_cast<uint8_t>(b[24]);
  switch (static_cast<uint8_t>(b[25])) {
    case 0:
    case 3:
      h.channels = 1;
      break;
    case 2:
      h.channels = 3;
      break;
    case 4:
      h.channels = 2;
      break;
    case 6:
      h.channels = 4;
      break;
    default:
      return InvalidArgumentError(what + ": PNG has an unknown colour type");
  }
  return h;
}

StatusOr<ImageHeader> ReadJpeg(std::string_view b, const std::string& what) {
  size_t at = 2;  // After SOI.
  while (at + 4 <= b.size()) {
    if (static_cast<uint8_t>(b[at]) != 0xff) {
      return InvalidArgumentError(what + ": malformed JPEG marker");
    }
    const uint8_t marker = static_cast<uint8_t>(b[at + 1]);
    if (marker == 0xff) {  // Fill byte.
      ++at;
      continue;
    }
    if (marker == 0x01 || (marker >= 0xd0 && marker <= 0xd7)) {  // No length.
      at += 2;
      continue;
    }
    const uint32_t length = Big16(b, at + 2);
    if (length < 2) return InvalidArgumentError(what + ": malformed JPEG segment");
    const bool frame =
        marker >= 0xc0 && marker <= 0xcf && marker != 0xc4 && marker != 0xc8 && marker != 0xcc;
    if (frame) {
      if (at + 4 + 6 > b.size() || length < 8) break;
      ImageHeader h;
      h.format = "jpeg";
      h.bit_depth = static_cast<uint8_t>(b[at + 4]);
      h.height = static_cast<int>(Big16(b, at + 5));
      h.width = static_cast<int>(Big16(b, at + 7));
      h.channels = static_cast<uint8_t>(b[at + 9]);
      if (h.width == 0 || h.height == 0 || h.channels == 0) {
        return InvalidArgumentError(what + ": JPEG declares an impossible size");
      }
      return h;
    }
    if (marker == 0xda || marker == 0xd9) break;  // Scan or end before any frame header.
    at += 2 + length;
  }
  return InvalidArgumentError(what + ": truncated JPEG header (no frame header)");
}

}  // namespace

StatusOr<ImageHeader> ReadImageHeader(std::string_view bytes, std::string_view what_view) {
  const std::string what(what_view);
  if (bytes.empty()) return InvalidArgumentError(what + ": empty (0 bytes)");
  if (bytes.size() >= 8 && bytes.substr(0, 8) == std::string_view("\x89PNG\r\n\x1a\n", 8)) {
    return ReadPng(bytes, what);
  }
  if (bytes.size() >= 3 && static_cast<uint8_t>(bytes[0]) == 0xff &&
      static_cast<uint8_t>(bytes[1]) == 0xd8 && static_cast<uint8_t>(bytes[2]) == 0xff) {
    return ReadJpeg(bytes, what);
  }
  return InvalidArgumentError(what + ": not a PNG or JPEG image");
}

}  // namespace exo::core
