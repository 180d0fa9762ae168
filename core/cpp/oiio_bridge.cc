#include "symlight-core/cpp/oiio_bridge.h"

#include <OpenImageIO/imageio.h>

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
    if (layer.empty() && spec.nchannels >= 1 && spec.nchannels <= 2) {
        rgb[0] = rgb[1] = rgb[2] = 0;  // grey (+ alpha)
        return true;
    }
    return false;
}

}  // namespace

OiioImage oiio_read_rgb(rust::Str path_str, rust::Str layer_str) {
    const std::string path = str(path_str), layer = str(layer_str);
    auto input = OIIO::ImageInput::open(path);
    if (!input) throw std::runtime_error(OIIO::geterror());
    int subimage = 0, rgb[3] = {-1, -1, -1};
    bool found = false;
    for (; input->seek_subimage(subimage, 0); ++subimage) {
        const OIIO::ImageSpec &spec = input->spec();
        if (pick_rgb(spec, layer, spec.get_string_attribute("name"), rgb)) {
            found = true;
            break;
        }
    }
    if (!found) {
        input->seek_subimage(0, 0);
        std::string have;
        for (const auto &n : input->spec().channelnames) have += (have.empty() ? "" : ", ") + n;
        throw std::runtime_error(layer.empty() ? "has no R, G, B channels (it has " + have + ")"
                                               : "has no layer or part \"" + layer + "\" with R, G, B (channels: " + have + ")");
    }
    const OIIO::ImageSpec spec = input->spec();
    std::vector<float> all(static_cast<size_t>(spec.width) * spec.height * spec.nchannels);
    if (!input->read_image(subimage, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, all.data())) {
        std::string why = input->geterror();
        throw std::runtime_error(why.empty() ? "could not read the pixels" : why);
    }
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

rust::String oiio_version() { return rust::String(OIIO_VERSION_STRING); }

}  // namespace symlight
