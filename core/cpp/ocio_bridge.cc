#include "symlight-core/cpp/ocio_bridge.h"

#include <sstream>
#include <stdexcept>
#include <string>

namespace OCIO = OCIO_NAMESPACE;

namespace symlight {

namespace {

std::string str(rust::Str s) { return std::string(s.data(), s.size()); }

std::unique_ptr<OcioConfig> checked(OCIO::ConstConfigRcPtr config) {
    config->validate();  // throws OCIO::Exception naming the problem
    return std::unique_ptr<OcioConfig>(new OcioConfig{config});
}

}  // namespace

std::unique_ptr<OcioConfig> ocio_config_from_file(rust::Str path) {
    return checked(OCIO::Config::CreateFromFile(str(path).c_str()));
}

std::unique_ptr<OcioConfig> ocio_config_from_yaml(rust::Str yaml) {
    std::istringstream stream(str(yaml));
    return checked(OCIO::Config::CreateFromStream(stream));
}

rust::Vec<rust::String> ocio_colour_spaces(const OcioConfig &c) {
    rust::Vec<rust::String> names;
    const int n = c.config->getNumColorSpaces(OCIO::SEARCH_REFERENCE_SPACE_ALL, OCIO::COLORSPACE_ALL);
    for (int i = 0; i < n; ++i) {
        names.push_back(rust::String(
            c.config->getColorSpaceNameByIndex(OCIO::SEARCH_REFERENCE_SPACE_ALL, OCIO::COLORSPACE_ALL, i)));
    }
    return names;
}

rust::String ocio_canonical_name(const OcioConfig &c, rust::Str name) {
    // getColorSpace resolves names, aliases and roles; an unknown name gives null, not an exception.
    auto space = c.config->getColorSpace(str(name).c_str());
    return rust::String(space ? space->getName() : "");
}

bool ocio_is_data(const OcioConfig &c, rust::Str name) {
    auto space = c.config->getColorSpace(str(name).c_str());
    return space && space->isData();
}

rust::String ocio_encoding(const OcioConfig &c, rust::Str name) {
    auto space = c.config->getColorSpace(str(name).c_str());
    return rust::String(space ? space->getEncoding() : "");
}

rust::String ocio_default_display(const OcioConfig &c) { return rust::String(c.config->getDefaultDisplay()); }

rust::String ocio_default_view(const OcioConfig &c, rust::Str display) {
    return rust::String(c.config->getDefaultView(str(display).c_str()));
}

std::unique_ptr<OcioProcessor> ocio_processor(const OcioConfig &c, rust::Str source, rust::Str target) {
    auto processor = c.config->getProcessor(str(source).c_str(), str(target).c_str());
    return std::unique_ptr<OcioProcessor>(new OcioProcessor{processor->getDefaultCPUProcessor()});
}

std::unique_ptr<OcioProcessor> ocio_display_processor(const OcioConfig &c, rust::Str source, rust::Str display,
                                                      rust::Str view) {
    auto transform = OCIO::DisplayViewTransform::Create();
    transform->setSrc(str(source).c_str());
    transform->setDisplay(str(display).c_str());
    transform->setView(str(view).c_str());
    auto processor = c.config->getProcessor(transform);
    return std::unique_ptr<OcioProcessor>(new OcioProcessor{processor->getDefaultCPUProcessor()});
}

void ocio_apply_planar(const OcioProcessor &p, rust::Slice<float> r, rust::Slice<float> g, rust::Slice<float> b) {
    if (r.size() != g.size() || r.size() != b.size()) throw std::invalid_argument("planes differ in length");
    if (r.size() == 0) return;
    OCIO::PlanarImageDesc desc(r.data(), g.data(), b.data(), nullptr, static_cast<long>(r.size()), 1);
    p.cpu->apply(desc);
}

}  // namespace symlight
