#include "symlight-core/cpp/oiio_bridge.h"

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <stdexcept>
#include <string>
#include <vector>

#include "symlight-core/src/io/oiio.rs.h"

namespace symlight {

namespace {

std::string str(rust::Str s) { return std::string(s.data(), s.size()); }

// Index of the channel called `name`, or -1.
int find_channel(const OIIO::ImageSpec &spec, const std::string &name) {
    for (int c = 0; c < spec.nchannels; ++c) {
        if (spec.channelnames[c] == name) return c;
    }
    return -1;
}

// The R, G, B channel indices for `layer` ("" = the unnamed layer), or false.
bool pick_rgb(const OIIO::ImageSpec &spec, const std::string &layer, const std::string &part, int rgb[3]) {
    const char *names[3] = {"R", "G", "B"};
    const bool part_matches = !layer.empty() && part == layer;
    for (int i = 0; i < 3; ++i) {
        std::string prefixed = layer.empty() || part_matches ? names[i] : layer + "." + names[i];
        rgb[i] = find_channel(spec, prefixed);
        if (rgb[i] < 0 && part_matches) rgb[i] = find_channel(spec, layer + "." + names[i]);
    }
    if (rgb[0] >= 0 && rgb[1] >= 0 && rgb[2] >= 0) return true;
    if (layer.empty() && spec.nchannels >= 3 && find_channel(spec, "R") < 0) {
        // Formats without channel names (or Y/Cb/Cr-free RGB): the first three channels.
        rgb[0] = 0, rgb[1] = 1, rgb[2] = 2;
        return true;
    }
    return false;
}

// Refuse a declared size over the limits before anything is allocated for it.
void check_size(const OIIO::ImageSpec &spec, size_t max_pixels, size_t max_channels, size_t max_bytes) {
    if (spec.width <= 0 || spec.height <= 0 || spec.nchannels <= 0) {
        throw std::runtime_error("declares an empty image (" + std::to_string(spec.width) + "x" +
                                 std::to_string(spec.height) + ", " + std::to_string(spec.nchannels) + " channels)");
    }
    const size_t w = static_cast<size_t>(spec.width), h = static_cast<size_t>(spec.height);
    const size_t channels = static_cast<size_t>(spec.nchannels);
    const std::string size = std::to_string(w) + "x" + std::to_string(h);
    if (w > max_pixels / h) {
        throw std::runtime_error("declares " + size + " pixels, more than the limit of " + std::to_string(max_pixels) +
                                 " (raise it with --max-pixels)");
    }
    if (channels > max_channels) {
        throw std::runtime_error("declares " + std::to_string(channels) + " channels, more than the limit of " +
                                 std::to_string(max_channels));
    }
    // The whole image as float, plus three planes of it.
    if (w * h > max_bytes / (4 * (channels + 3))) {
        throw std::runtime_error("declares " + size + " x " + std::to_string(channels) +
                                 " channels, more decoded bytes than the limit of " +
                                 std::to_string(max_bytes >> 20) + " MiB");
    }
}

// The channels' names, comma-separated, for errors.
std::string channel_names(const OIIO::ImageSpec &spec) {
    std::string names;
    for (const auto &n : spec.channelnames) names += (names.empty() ? "" : ", ") + n;
    return names;
}

}  // namespace

OiioFrame::OiioFrame(std::unique_ptr<OIIO::ImageInput> input, int subimage, std::vector<int> picked)
    : input_(std::move(input)), subimage_(subimage), picked_(std::move(picked)), spec_(input_->spec()) {}

size_t OiioFrame::width() const { return static_cast<size_t>(spec_.width); }
size_t OiioFrame::height() const { return static_cast<size_t>(spec_.height); }
rust::String OiioFrame::format() const { return rust::String(spec_.format.c_str()); }
rust::String OiioFrame::colorspace() const { return rust::String(spec_.get_string_attribute("oiio:ColorSpace")); }

int OiioFrame::first_channel() const { return *std::min_element(picked_.begin(), picked_.end()); }

size_t OiioFrame::span() const {
    return static_cast<size_t>(*std::max_element(picked_.begin(), picked_.end()) + 1 - first_channel());
}

void OiioFrame::decode() {
    const int begin = first_channel(), end = begin + static_cast<int>(span());
    decoded_.resize(width() * height() * span());
    if (!input_->read_image(subimage_, 0, begin, end, OIIO::TypeDesc::FLOAT, decoded_.data())) {
        std::string why = input_->geterror();
        throw std::runtime_error(why.empty() ? "could not read the pixels" : why);
    }
}

void OiioFrame::copy_plane(size_t index, rust::Slice<float> plane) const {
    const size_t pixels = width() * height(), span = this->span();
    // Images are never empty (check_size), so an undecoded frame fails the size test.
    if (index >= picked_.size() || plane.size() != pixels || decoded_.size() != pixels * span) {
        throw std::runtime_error("no such decoded plane");
    }
    const float *in = decoded_.data() + (picked_[index] - first_channel());
    float *out = plane.data();
    for (size_t p = 0; p < pixels; ++p) out[p] = in[p * span];
}

std::unique_ptr<OiioFrame> oiio_open_rgb(rust::Str path_str, rust::Str layer_str, size_t max_pixels,
                                         size_t max_channels, size_t max_bytes) {
    const std::string path = str(path_str), layer = str(layer_str);
    auto input = OIIO::ImageInput::open(path);
    if (!input) throw std::runtime_error(OIIO::geterror());
    int subimage = 0, rgb[3] = {-1, -1, -1};
    bool found = false;
    for (; input->seek_subimage(subimage, 0); ++subimage) {
        const OIIO::ImageSpec &spec = input->spec();
        if (static_cast<size_t>(std::max(spec.nchannels, 0)) > max_channels) {
            check_size(spec, max_pixels, max_channels, max_bytes);
        }
        if (pick_rgb(spec, layer, spec.get_string_attribute("name"), rgb)) {
            found = true;
            break;
        }
    }
    if (!found) {
        input->seek_subimage(0, 0);
        const std::string have = channel_names(input->spec());
        throw std::runtime_error(layer.empty() ? "has no R, G and B channels (it has " + have +
                                                     "): a capture frame must be colour"
                                               : "has no layer or part \"" + layer + "\" with R, G, B (channels: " + have + ")");
    }
    check_size(input->spec(), max_pixels, max_channels, max_bytes);
    return std::make_unique<OiioFrame>(std::move(input), subimage, std::vector<int>{rgb[0], rgb[1], rgb[2]});
}

// One channel of the first subimage: the one named `channel` (any case), else a grey image's
// only channel (or its Y), so a one-channel mask painted anywhere reads as it looks.
std::unique_ptr<OiioFrame> oiio_open_channel(rust::Str path_str, rust::Str channel_str, size_t max_pixels,
                                             size_t max_channels, size_t max_bytes) {
    const std::string path = str(path_str), channel = str(channel_str);
    auto input = OIIO::ImageInput::open(path);
    if (!input) throw std::runtime_error(OIIO::geterror());
    const OIIO::ImageSpec &spec = input->spec();
    check_size(spec, max_pixels, max_channels, max_bytes);
    int index = -1;
    for (int c = 0; c < spec.nchannels; ++c) {
        if (OIIO::Strutil::iequals(spec.channelnames[c], channel)) index = c;
    }
    for (int c = 0; index < 0 && c < spec.nchannels; ++c) {
        if (spec.nchannels == 1 || OIIO::Strutil::iequals(spec.channelnames[c], "Y")) index = c;
    }
    if (index < 0) throw std::runtime_error("has no channel " + channel + " (it has " + channel_names(spec) + ")");
    return std::make_unique<OiioFrame>(std::move(input), 0, std::vector<int>{index});
}

rust::String oiio_version() { return rust::String(OIIO_VERSION_STRING); }

}  // namespace symlight
