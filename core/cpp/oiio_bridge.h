// The OpenImageIO side of symlight-core's `oiio` bridge: open one RGB image (or one channel)
// and decode it as float planes into buffers the Rust side owns.
#pragma once
#include <OpenImageIO/imageio.h>

#include <cstddef>
#include <memory>
#include <vector>

#include "rust/cxx.h"

namespace symlight {

// An opened image and the channels picked from it (R, G, B, or one): its size and tags are
// known before any pixel is decoded, so the caller allocates the planes it decodes into.
class OiioFrame {
   public:
    OiioFrame(std::unique_ptr<OIIO::ImageInput> input, int subimage, std::vector<int> picked);
    size_t width() const;
    size_t height() const;
    rust::String format() const;
    rust::String colorspace() const;
    // Decode the picked channels (the span of channels that holds them, interleaved as float).
    void decode();
    // Picked channel `index` of the decoded pixels into `plane` (width × height floats).
    void copy_plane(size_t index, rust::Slice<float> plane) const;

   private:
    // The first of the channels decoded, and how many: the span that holds the picked ones.
    int first_channel() const;
    size_t span() const;

    std::unique_ptr<OIIO::ImageInput> input_;
    int subimage_;
    std::vector<int> picked_;
    OIIO::ImageSpec spec_;
    std::vector<float> decoded_;
};

std::unique_ptr<OiioFrame> oiio_open_rgb(rust::Str path, rust::Str layer, size_t max_pixels, size_t max_channels,
                                         size_t max_bytes);
std::unique_ptr<OiioFrame> oiio_open_channel(rust::Str path, rust::Str channel, size_t max_pixels,
                                             size_t max_channels, size_t max_bytes);
rust::String oiio_version();

}  // namespace symlight
