// What a PNG or JPEG file says about itself in its first bytes: format, size, bit depth. Read
// before decoding, so that a file declaring 40000 x 40000 pixels is refused before any decoder
// allocates for it, and so that bytes that are neither format are named as such.
#ifndef EXO_CORE_IMAGE_HEADER_H_
#define EXO_CORE_IMAGE_HEADER_H_

#include <string>
#include <string_view>

#include "core/status.h"

namespace exo::core {

struct ImageHeader {
  std::string format;  // "png" or "jpeg".
  int width = 0;
  int height = 0;
  int bit_depth = 0;  // Bits per sample: PNG 1-16, JPEG 8 or 12.
  int channels = 0;   // PNG: 1 grey, 2 grey+alpha, 3 RGB, 4 RGBA, 1 palette; JPEG: components.
};

// InvalidArgument naming `what` for bytes that are neither PNG nor JPEG, or whose header is
// truncated or impossible (zero size).
StatusOr<ImageHeader> ReadImageHeader(std::string_view bytes, std::string_view what);

}  // namespace exo::core

#endif  // EXO_CORE_IMAGE_HEADER_H_
