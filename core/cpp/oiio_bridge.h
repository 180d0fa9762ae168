// The OpenImageIO side of symlight-core's `oiio` bridge: read one RGB image (or one channel) as float.
#pragma once
#include <cstddef>

#include "rust/cxx.h"

namespace symlight {

struct OiioImage;

OiioImage oiio_read_rgb(rust::Str path, rust::Str layer, size_t max_pixels, size_t max_channels, size_t max_bytes);
OiioImage oiio_read_channel(rust::Str path, rust::Str channel, size_t max_pixels, size_t max_channels,
                            size_t max_bytes);
rust::String oiio_version();

}  // namespace symlight
