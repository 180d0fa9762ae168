// The OpenColorIO side of symlight-core's `ocio` bridge: a config and CPU processors, nothing more.
#pragma once
#include <memory>

#include <OpenColorIO/OpenColorIO.h>

#include "rust/cxx.h"

namespace symlight {

struct OcioConfig {
    OCIO_NAMESPACE::ConstConfigRcPtr config;
};

struct OcioProcessor {
    OCIO_NAMESPACE::ConstCPUProcessorRcPtr cpu;
};

std::unique_ptr<OcioConfig> ocio_config_from_file(rust::Str path);
std::unique_ptr<OcioConfig> ocio_config_from_yaml(rust::Str yaml);
rust::Vec<rust::String> ocio_colour_spaces(const OcioConfig &config);
rust::String ocio_canonical_name(const OcioConfig &config, rust::Str name);
bool ocio_is_data(const OcioConfig &config, rust::Str name);
rust::String ocio_encoding(const OcioConfig &config, rust::Str name);
rust::String ocio_default_display(const OcioConfig &config);
rust::String ocio_default_view(const OcioConfig &config, rust::Str display);
std::unique_ptr<OcioProcessor> ocio_processor(const OcioConfig &config, rust::Str source, rust::Str target);
std::unique_ptr<OcioProcessor> ocio_display_processor(const OcioConfig &config, rust::Str source,
                                                      rust::Str display, rust::Str view);
void ocio_apply_planar(const OcioProcessor &processor, rust::Slice<float> r, rust::Slice<float> g,
                       rust::Slice<float> b);

}  // namespace symlight
