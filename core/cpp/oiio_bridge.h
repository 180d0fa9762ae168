// The OpenImageIO side of symlight-core's `oiio` bridge: read one RGB image as float.
#pragma once
#include "rust/cxx.h"

namespace symlight {

struct OiioImage;

OiioImage oiio_read_rgb(rust::Str path, rust::Str layer);
rust::String oiio_version();

}  // namespace symlight
