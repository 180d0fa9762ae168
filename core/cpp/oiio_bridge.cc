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

// Read channels [begin, end) of `subimage` as float into `pixels`, or throw OIIO's reason.
void read_or_throw(OIIO::ImageInput &input, int subimage, int begin, int end, float *pixels) {
    if (!input.read_image(subimage, 0, begin, end, OIIO::TypeDesc::FLOAT, pixels)) {
        std::string why = input.geterror();
        throw std::runtime_error(why.empty() ? "could not read the pixels" : why);
    }
}

}  // namespace

OiioImage oiio_read_rgb(rust::Str path_str, rust::Str layer_str, size_t max_pixels, size_t max_channels,
                        size_t max_bytes) {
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
    const OIIO::ImageSpec spec = input->spec();
    check_size(spec, max_pixels, max_channels, max_bytes);
    std::vector<float> all(static_cast<size_t>(spec.width) * spec.height * spec.nchannels);
    read_or_throw(*input, subimage, 0, spec.nchannels, all.data());
    OiioImage out;
    out.width = spec.width;
    out.height = spec.height;
    out.format = rust::String(spec.format.c_str());
    out.colorspace = rust::String(spec.get_string_attribute("oiio:ColorSpace"));
    const size_t pixels = static_cast<size_t>(spec.width) * spec.height;
    out.rgb.reserve(pixels * 3);
    for (size_t p = 0; p < pixels; ++p) {
        for (int i = 0; i < 3; ++i) out.rgb.push_back(all[p * spec.nchannels + rgb[i]]);
    }
    return out;
}

// One channel of the first subimage: the one named `channel` (any case), else a grey image's
// only channel (or its Y), so a one-channel mask painted anywhere reads as it looks.
OiioImage oiio_read_channel(rust::Str path_str, rust::Str channel_str, size_t max_pixels, size_t max_channels,
                            size_t max_bytes) {
    const std::string path = str(path_str), channel = str(channel_str);
    auto input = OIIO::ImageInput::open(path);
    if (!input) throw std::runtime_error(OIIO::geterror());
    const OIIO::ImageSpec spec = input->spec();
    check_size(spec, max_pixels, max_channels, max_bytes);
    int index = -1;
    for (int c = 0; c < spec.nchannels; ++c) {
        if (OIIO::Strutil::iequals(spec.channelnames[c], channel)) index = c;
    }
    for (int c = 0; index < 0 && c < spec.nchannels; ++c) {
        if (spec.nchannels == 1 || OIIO::Strutil::iequals(spec.channelnames[c], "Y")) index = c;
    }
    if (index < 0) throw std::runtime_error("has no channel " + channel + " (it has " + channel_names(spec) + ")");
    OiioImage out;
    out.width = spec.width;
    out.height = spec.height;
    out.format = rust::String(spec.format.c_str());
    out.colorspace = rust::String(spec.get_string_attribute("oiio:ColorSpace"));
    std::vector<float> plane(static_cast<size_t>(spec.width) * spec.height);
    read_or_throw(*input, 0, index, index + 1, plane.data());
    out.rgb.reserve(plane.size());
    for (float v : plane) out.rgb.push_back(v);
    return out;
}

rust::String oiio_version() { return rust::String(OIIO_VERSION_STRING); }

}  // namespace symlight
