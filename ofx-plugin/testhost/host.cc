// symlight-ofx-host: a minimal OpenFX host for testing and benchmarking the symlight bundle.
//
// Built on the official OFX HostSupport library (as Natron's host is), so the plugin meets the
// reference implementation of the property, parameter, image-effect, message and memory suites
// rather than an imitation of them. It loads bundles through the C ABI (dlopen + OfxGetPlugin,
// done by HostSupport's plugin cache), runs load, describe, describe-in-context, create-instance,
// clip preferences, begin-sequence, render (tiles on several threads at once) and end-sequence on
// real float RGBA buffers, and writes the output.
//
// Images are raw files: width × height RGBA float32 pixels, row y = 0 first (OFX's y runs up).
//
//   symlight-ofx-host --plugin-path DIR --effect ID [--context general|filter] --size W H
//       [--input CLIP=FILE]... [--param NAME=V[,V...]]... [--window X1 Y1 X2 Y2] [--scale S]
//       [--tile N] [--threads T] [--repeat R] [--negative-row-bytes] [--no-message-suite-v2] [--out FILE]
//
// Exit status: 0 on success; 2 if an action failed (the plugin's messages are printed); 1 on
// bad usage or I/O errors.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

// HostSupport's headers depend on one another in this order.
#include "ofxCore.h"
#include "ofxImageEffect.h"
#include "ofxhBinary.h"
#include "ofxhPropertySuite.h"
#include "ofxhClip.h"
#include "ofxhParam.h"
#include "ofxhMemory.h"
#include "ofxhImageEffect.h"
#include "ofxhPluginAPICache.h"
#include "ofxhPluginCache.h"
#include "ofxhHost.h"
#include "ofxhImageEffectAPI.h"

namespace {

namespace H = OFX::Host;

// ---------------------------------------------------------------------------------------------
// What the command line asks for.

struct Buffer {
    int width = 0, height = 0;
    std::vector<float> pixels;  // RGBA, row y = 0 first
};

struct Options {
    std::string pluginPath, effect, context = kOfxImageEffectContextGeneral, out;
    int width = 0, height = 0;
    std::map<std::string, std::string> inputs;
    std::map<std::string, std::vector<double>> params;
    OfxRectI window{0, 0, 0, 0};
    bool windowSet = false;
    double scale = 1.0;
    int tile = 0, threads = 1, repeat = 1;
    bool negativeRowBytes = false;
    // Offer no message suite V2 (optional since OFX 1.2; some hosts lack it).
    bool noMessageSuiteV2 = false;
};

Options gOptions;
std::map<std::string, Buffer> gImages;  // by clip name; "Output" too
std::mutex gMessagesMutex;
std::vector<std::string> gMessages;

void record(const char* type, const char* format, va_list args) {
    char text[4096];
    vsnprintf(text, sizeof text, format ? format : "", args);
    std::lock_guard<std::mutex> lock(gMessagesMutex);
    gMessages.push_back(std::string(type ? type : "message") + ": " + text);
    std::cerr << "plugin " << gMessages.back() << "\n";
}

// ---------------------------------------------------------------------------------------------
// The host, its effect instances, clips, images and parameters.

class Image : public H::ImageEffect::Image {
public:
    Image(H::ImageEffect::ClipInstance& clip, Buffer& buffer, double scale, const std::string& id)
        : H::ImageEffect::Image(clip, scale, scale, dataFor(buffer), boundsOf(buffer), boundsOf(buffer),
                                rowBytesFor(buffer), kOfxImageFieldNone, id) {}

private:
    static OfxRectI boundsOf(const Buffer& b) { return OfxRectI{0, 0, b.width, b.height}; }
    static int stride(const Buffer& b) { return b.width * 4 * int(sizeof(float)); }
    // With --negative-row-bytes the same pixels are presented top-down: row 0 last in memory.
    // (The buffer is stored that way by loadRaw/saveRaw.)
    static void* dataFor(Buffer& b) {
        float* base = b.pixels.data();
        return gOptions.negativeRowBytes ? static_cast<void*>(base + size_t(b.height - 1) * b.width * 4) : base;
    }
    static int rowBytesFor(const Buffer& b) { return gOptions.negativeRowBytes ? -stride(b) : stride(b); }
};

class Clip : public H::ImageEffect::ClipInstance {
public:
    Clip(H::ImageEffect::Instance* effect, H::ImageEffect::ClipDescriptor* desc)
        : H::ImageEffect::ClipInstance(effect, *desc), name_(desc->getName()) {}

    const std::string& getUnmappedBitDepth() const override {
        static const std::string d = kOfxBitDepthFloat;
        return d;
    }
    const std::string& getUnmappedComponents() const override {
        static const std::string c = kOfxImageComponentRGBA;
        return c;
    }
    const std::string& getPremult() const override {
        static const std::string p = kOfxImageOpaque;
        return p;
    }
    double getAspectRatio() const override { return 1.0; }
    double getFrameRate() const override { return 24.0; }
    void getFrameRange(double& start, double& end) const override { start = end = 0; }
    const std::string& getFieldOrder() const override {
        static const std::string f = kOfxImageFieldNone;
        return f;
    }
    bool getConnected() const override { return gImages.count(name_) > 0; }
    double getUnmappedFrameRate() const override { return 24.0; }
    void getUnmappedFrameRange(double& start, double& end) const override { start = end = 0; }
    bool getContinuousSamples() const override { return false; }

    H::ImageEffect::Image* getImage(OfxTime, const OfxRectD*) override {
        auto found = gImages.find(name_);
        if (found == gImages.end()) return nullptr;
        return new Image(*this, found->second, gOptions.scale, name_);
    }

    OfxRectD getRegionOfDefinition(OfxTime) const override {
        auto found = gImages.find(name_);
        if (found == gImages.end()) return OfxRectD{0, 0, 0, 0};
        // Canonical coordinates: pixels divided by the render scale.
        return OfxRectD{0, 0, found->second.width / gOptions.scale, found->second.height / gOptions.scale};
    }

private:
    std::string name_;
};

// Parameter values: the descriptor's defaults, replaced by --param values.
std::vector<double> valuesOf(const std::string& name, H::Param::Descriptor& d, int dims, bool integer) {
    auto given = gOptions.params.find(name);
    if (given != gOptions.params.end()) {
        if (int(given->second.size()) != dims) {
            throw std::runtime_error("--param " + name + " needs " + std::to_string(dims) + " value(s)");
        }
        return given->second;
    }
    std::vector<double> v(dims);
    for (int i = 0; i < dims; ++i) {
        v[i] = integer ? d.getProperties().getIntProperty(kOfxParamPropDefault, i)
                       : d.getProperties().getDoubleProperty(kOfxParamPropDefault, i);
    }
    return v;
}

class DoubleParam : public H::Param::DoubleInstance {
public:
    DoubleParam(H::Param::SetInstance* set, const std::string& name, H::Param::Descriptor& d)
        : H::Param::DoubleInstance(d, set), v_(valuesOf(name, d, 1, false)[0]) {}
    OfxStatus get(double& v) override { return v = v_, kOfxStatOK; }
    OfxStatus get(OfxTime, double& v) override { return v = v_, kOfxStatOK; }
    OfxStatus set(double v) override { return v_ = v, kOfxStatOK; }
    OfxStatus set(OfxTime, double v) override { return v_ = v, kOfxStatOK; }
    OfxStatus derive(OfxTime, double& v) override { return v = 0, kOfxStatOK; }
    OfxStatus integrate(OfxTime t1, OfxTime t2, double& v) override { return v = v_ * (t2 - t1), kOfxStatOK; }

private:
    double v_;
};

class BooleanParam : public H::Param::BooleanInstance {
public:
    BooleanParam(H::Param::SetInstance* set, const std::string& name, H::Param::Descriptor& d)
        : H::Param::BooleanInstance(d, set), v_(valuesOf(name, d, 1, true)[0] != 0) {}
    OfxStatus get(bool& v) override { return v = v_, kOfxStatOK; }
    OfxStatus get(OfxTime, bool& v) override { return v = v_, kOfxStatOK; }
    OfxStatus set(bool v) override { return v_ = v, kOfxStatOK; }
    OfxStatus set(OfxTime, bool v) override { return v_ = v, kOfxStatOK; }

private:
    bool v_;
};

class ChoiceParam : public H::Param::ChoiceInstance {
public:
    ChoiceParam(H::Param::SetInstance* set, const std::string& name, H::Param::Descriptor& d)
        : H::Param::ChoiceInstance(d, set), v_(int(valuesOf(name, d, 1, true)[0])) {}
    OfxStatus get(int& v) override { return v = v_, kOfxStatOK; }
    OfxStatus get(OfxTime, int& v) override { return v = v_, kOfxStatOK; }
    OfxStatus set(int v) override { return v_ = v, kOfxStatOK; }
    OfxStatus set(OfxTime, int v) override { return v_ = v, kOfxStatOK; }

private:
    int v_;
};

class RGBParam : public H::Param::RGBInstance {
public:
    RGBParam(H::Param::SetInstance* set, const std::string& name, H::Param::Descriptor& d)
        : H::Param::RGBInstance(d, set), v_(valuesOf(name, d, 3, false)) {}
    OfxStatus get(double& r, double& g, double& b) override { return r = v_[0], g = v_[1], b = v_[2], kOfxStatOK; }
    OfxStatus get(OfxTime, double& r, double& g, double& b) override { return get(r, g, b); }
    OfxStatus set(double r, double g, double b) override { return v_ = {r, g, b}, kOfxStatOK; }
    OfxStatus set(OfxTime, double r, double g, double b) override { return set(r, g, b); }

private:
    std::vector<double> v_;
};

class Effect : public H::ImageEffect::Instance {
public:
    Effect(H::ImageEffect::ImageEffectPlugin* plugin, H::ImageEffect::Descriptor& desc, const std::string& context)
        : H::ImageEffect::Instance(plugin, desc, context, false) {}

    const std::string& getDefaultOutputFielding() const override {
        static const std::string f = kOfxImageFieldNone;
        return f;
    }
    H::ImageEffect::ClipInstance* newClipInstance(H::ImageEffect::Instance* effect, H::ImageEffect::ClipDescriptor* desc,
                                                  int) override {
        return new Clip(effect, desc);
    }
    OfxStatus vmessage(const char* type, const char*, const char* format, va_list args) override {
        record(type, format, args);
        return kOfxStatOK;
    }
    OfxStatus setPersistentMessage(const char* type, const char*, const char* format, va_list args) override {
        record(type, format, args);
        return kOfxStatOK;
    }
    OfxStatus clearPersistentMessage() override { return kOfxStatOK; }
    void getProjectSize(double& x, double& y) const override { x = gOptions.width, y = gOptions.height; }
    void getProjectOffset(double& x, double& y) const override { x = y = 0; }
    void getProjectExtent(double& x, double& y) const override { x = gOptions.width, y = gOptions.height; }
    double getProjectPixelAspectRatio() const override { return 1.0; }
    double getEffectDuration() const override { return 1.0; }
    double getFrameRate() const override { return 24.0; }
    double getFrameRecursive() const override { return 0.0; }
    void getRenderScaleRecursive(double& x, double& y) const override { x = y = gOptions.scale; }

    H::Param::Instance* newParam(const std::string& name, H::Param::Descriptor& d) override {
        const std::string& type = d.getType();
        if (type == kOfxParamTypeDouble) return new DoubleParam(this, name, d);
        if (type == kOfxParamTypeBoolean) return new BooleanParam(this, name, d);
        if (type == kOfxParamTypeChoice) return new ChoiceParam(this, name, d);
        if (type == kOfxParamTypeRGB) return new RGBParam(this, name, d);
        if (type == kOfxParamTypePage) return new H::Param::PageInstance(d, this);
        if (type == kOfxParamTypeGroup) return new H::Param::GroupInstance(d, this);
        std::cerr << "test host: parameter " << name << " has a type this host does not implement: " << type << "\n";
        return nullptr;
    }
    OfxStatus editBegin(const std::string&) override { return kOfxStatOK; }
    OfxStatus editEnd() override { return kOfxStatOK; }
    void progressStart(const std::string&, const std::string&) override {}
    void progressEnd() override {}
    bool progressUpdate(double) override { return true; }
    double timeLineGetTime() override { return 0; }
    void timeLineGotoTime(double) override {}
    void timeLineGetBounds(double& t1, double& t2) override { t1 = t2 = 0; }
};

class Host : public H::ImageEffect::Host {
public:
    const void* fetchSuite(const char* suiteName, int suiteVersion) override {
        if (gOptions.noMessageSuiteV2 && std::strcmp(suiteName, kOfxMessageSuite) == 0 && suiteVersion == 2) {
            return nullptr;
        }
        return H::ImageEffect::Host::fetchSuite(suiteName, suiteVersion);
    }

    Host() {
        _properties.setStringProperty(kOfxPropName, "org.symlight.testhost");
        _properties.setStringProperty(kOfxPropLabel, "symlight test host");
        _properties.setIntProperty(kOfxPropAPIVersion, 1, 0);
        _properties.setIntProperty(kOfxPropAPIVersion, 4, 1);
        _properties.setIntProperty(kOfxPropVersion, 1, 0);
        _properties.setStringProperty(kOfxPropVersionLabel, "1.0");
        _properties.setIntProperty(kOfxImageEffectHostPropIsBackground, 1);
        _properties.setIntProperty(kOfxImageEffectPropSupportsOverlays, 0);
        _properties.setIntProperty(kOfxImageEffectPropSupportsMultiResolution, 1);
        _properties.setIntProperty(kOfxImageEffectPropSupportsTiles, 1);
        _properties.setIntProperty(kOfxImageEffectPropTemporalClipAccess, 0);
        _properties.setStringProperty(kOfxImageEffectPropSupportedComponents, kOfxImageComponentRGBA, 0);
        _properties.setStringProperty(kOfxImageEffectPropSupportedContexts, kOfxImageEffectContextFilter, 0);
        _properties.setStringProperty(kOfxImageEffectPropSupportedContexts, kOfxImageEffectContextGeneral, 1);
        _properties.setIntProperty(kOfxImageEffectPropSupportsMultipleClipDepths, 0);
        _properties.setIntProperty(kOfxImageEffectPropSupportsMultipleClipPARs, 0);
        _properties.setIntProperty(kOfxImageEffectPropSetableFrameRate, 0);
        _properties.setIntProperty(kOfxImageEffectPropSetableFielding, 0);
        _properties.setIntProperty(kOfxParamHostPropSupportsCustomInteract, 0);
        _properties.setIntProperty(kOfxParamHostPropSupportsStringAnimation, 0);
        _properties.setIntProperty(kOfxParamHostPropSupportsChoiceAnimation, 0);
        _properties.setIntProperty(kOfxParamHostPropSupportsBooleanAnimation, 0);
        _properties.setIntProperty(kOfxParamHostPropSupportsCustomAnimation, 0);
        _properties.setIntProperty(kOfxParamHostPropMaxParameters, -1);
        _properties.setIntProperty(kOfxParamHostPropMaxPages, 0);
        _properties.setIntProperty(kOfxParamHostPropPageRowColumnCount, 0, 0);
        _properties.setIntProperty(kOfxParamHostPropPageRowColumnCount, 0, 1);
    }

    H::ImageEffect::Instance* newInstance(void*, H::ImageEffect::ImageEffectPlugin* plugin,
                                          H::ImageEffect::Descriptor& desc, const std::string& context) override {
        return new Effect(plugin, desc, context);
    }
    H::ImageEffect::Descriptor* makeDescriptor(H::ImageEffect::ImageEffectPlugin* plugin) override {
        return new H::ImageEffect::Descriptor(plugin);
    }
    H::ImageEffect::Descriptor* makeDescriptor(const H::ImageEffect::Descriptor& root,
                                               H::ImageEffect::ImageEffectPlugin* plugin) override {
        return new H::ImageEffect::Descriptor(root, plugin);
    }
    H::ImageEffect::Descriptor* makeDescriptor(const std::string& bundlePath,
                                               H::ImageEffect::ImageEffectPlugin* plugin) override {
        return new H::ImageEffect::Descriptor(bundlePath, plugin);
    }
    OfxStatus vmessage(const char* type, const char*, const char* format, va_list args) override {
        record(type, format, args);
        return kOfxStatOK;
    }
    OfxStatus setPersistentMessage(const char* type, const char*, const char* format, va_list args) override {
        record(type, format, args);
        return kOfxStatOK;
    }
    OfxStatus clearPersistentMessage() override { return kOfxStatOK; }
};

// ---------------------------------------------------------------------------------------------
// Files and arguments.

// Rows are stored in memory in the order the images are presented (see Image::dataFor).
size_t memoryRow(const Buffer& b, int y) { return size_t(gOptions.negativeRowBytes ? b.height - 1 - y : y); }

Buffer loadRaw(const std::string& path, int width, int height) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error(path + ": cannot open");
    Buffer b;
    b.width = width;
    b.height = height;
    b.pixels.resize(size_t(width) * height * 4);
    std::vector<float> row(size_t(width) * 4);
    for (int y = 0; y < height; ++y) {
        if (!in.read(reinterpret_cast<char*>(row.data()), std::streamsize(row.size() * sizeof(float)))) {
            throw std::runtime_error(path + ": shorter than " + std::to_string(width) + "×" + std::to_string(height) +
                                     " RGBA float pixels");
        }
        std::copy(row.begin(), row.end(), b.pixels.begin() + memoryRow(b, y) * width * 4);
    }
    return b;
}

void saveRaw(const std::string& path, const Buffer& b) {
    const std::string partial = path + ".partial";
    {
        std::ofstream out(partial, std::ios::binary);
        for (int y = 0; y < b.height; ++y) {
            out.write(reinterpret_cast<const char*>(b.pixels.data() + memoryRow(b, y) * b.width * 4),
                      std::streamsize(size_t(b.width) * 4 * sizeof(float)));
        }
        if (!out) throw std::runtime_error(partial + ": write failed");
    }
    if (std::rename(partial.c_str(), path.c_str()) != 0) throw std::runtime_error(path + ": cannot rename into place");
}

std::vector<double> parseNumbers(const std::string& text) {
    std::vector<double> values;
    std::stringstream s(text);
    std::string item;
    while (std::getline(s, item, ',')) values.push_back(std::stod(item));
    return values;
}

void parseArguments(int argc, char** argv) {
    auto need = [&](int& i, int n) {
        if (i + n >= argc) throw std::runtime_error(std::string(argv[i]) + " needs " + std::to_string(n) + " value(s)");
    };
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        if (a == "--plugin-path") need(i, 1), gOptions.pluginPath = argv[++i];
        else if (a == "--effect") need(i, 1), gOptions.effect = argv[++i];
        else if (a == "--context") need(i, 1), gOptions.context = std::string("OfxImageEffectContext") +
                                                         (std::string(argv[i + 1]) == "filter" ? "Filter" : "General"), ++i;
        else if (a == "--size") need(i, 2), gOptions.width = std::stoi(argv[i + 1]), gOptions.height = std::stoi(argv[i + 2]), i += 2;
        else if (a == "--input") {
            need(i, 1);
            const std::string v = argv[++i];
            const size_t eq = v.find('=');
            if (eq == std::string::npos) throw std::runtime_error("--input wants CLIP=FILE, got " + v);
            gOptions.inputs[v.substr(0, eq)] = v.substr(eq + 1);
        } else if (a == "--param") {
            need(i, 1);
            const std::string v = argv[++i];
            const size_t eq = v.find('=');
            if (eq == std::string::npos) throw std::runtime_error("--param wants NAME=V[,V...], got " + v);
            gOptions.params[v.substr(0, eq)] = parseNumbers(v.substr(eq + 1));
        } else if (a == "--window") {
            need(i, 4);
            gOptions.window = OfxRectI{std::stoi(argv[i + 1]), std::stoi(argv[i + 2]), std::stoi(argv[i + 3]), std::stoi(argv[i + 4])};
            gOptions.windowSet = true;
            i += 4;
        } else if (a == "--scale") need(i, 1), gOptions.scale = std::stod(argv[++i]);
        else if (a == "--tile") need(i, 1), gOptions.tile = std::stoi(argv[++i]);
        else if (a == "--threads") need(i, 1), gOptions.threads = std::max(1, std::stoi(argv[++i]));
        else if (a == "--repeat") need(i, 1), gOptions.repeat = std::max(1, std::stoi(argv[++i]));
        else if (a == "--negative-row-bytes") gOptions.negativeRowBytes = true;
        else if (a == "--no-message-suite-v2") gOptions.noMessageSuiteV2 = true;
        else if (a == "--out") need(i, 1), gOptions.out = argv[++i];
        else throw std::runtime_error("unknown argument " + a);
    }
    if (gOptions.pluginPath.empty() || gOptions.effect.empty() || gOptions.width <= 0 || gOptions.height <= 0) {
        throw std::runtime_error("--plugin-path, --effect and --size are required");
    }
    if (!gOptions.windowSet) gOptions.window = OfxRectI{0, 0, gOptions.width, gOptions.height};
}

// The render window cut into tiles of --tile pixels (one tile if 0).
std::vector<OfxRectI> tilesOf(const OfxRectI& w, int tile) {
    if (tile <= 0) return {w};
    std::vector<OfxRectI> tiles;
    for (int y = w.y1; y < w.y2; y += tile)
        for (int x = w.x1; x < w.x2; x += tile)
            tiles.push_back(OfxRectI{x, y, std::min(x + tile, w.x2), std::min(y + tile, w.y2)});
    if (tiles.empty()) tiles.push_back(w);  // an empty window is still one render call
    return tiles;
}

const char* statusName(OfxStatus s) {
    switch (s) {
        case kOfxStatOK: return "kOfxStatOK";
        case kOfxStatFailed: return "kOfxStatFailed";
        case kOfxStatErrFatal: return "kOfxStatErrFatal";
        case kOfxStatErrUnknown: return "kOfxStatErrUnknown";
        case kOfxStatErrMissingHostFeature: return "kOfxStatErrMissingHostFeature";
        case kOfxStatErrUnsupported: return "kOfxStatErrUnsupported";
        case kOfxStatErrBadHandle: return "kOfxStatErrBadHandle";
        case kOfxStatErrBadIndex: return "kOfxStatErrBadIndex";
        case kOfxStatErrValue: return "kOfxStatErrValue";
        case kOfxStatErrMemory: return "kOfxStatErrMemory";
        case kOfxStatReplyDefault: return "kOfxStatReplyDefault";
        default: return "another status";
    }
}

bool ok(OfxStatus s) { return s == kOfxStatOK || s == kOfxStatReplyDefault; }

int run() {
    for (const auto& input : gOptions.inputs) {
        const int w = int(std::lround(gOptions.width)), h = int(std::lround(gOptions.height));
        gImages[input.first] = loadRaw(input.second, w, h);
    }
    Buffer& output = gImages["Output"];
    output.width = gOptions.width;
    output.height = gOptions.height;
    output.pixels.assign(size_t(output.width) * output.height * 4, 0.0f);

    H::PluginCache::getPluginCache()->setCacheVersion("symlightTestHostV1");
    Host host;
    H::ImageEffect::PluginCache effects(host);
    effects.registerInCache(*H::PluginCache::getPluginCache());
    H::PluginCache::getPluginCache()->addFileToPath(gOptions.pluginPath);
    H::PluginCache::getPluginCache()->scanPluginFiles();  // dlopen, OfxGetNumberOfPlugins, OfxGetPlugin

    H::ImageEffect::ImageEffectPlugin* plugin = effects.getPluginById(gOptions.effect);
    if (!plugin) {
        std::cerr << "test host: no effect " << gOptions.effect << " under " << gOptions.pluginPath << "\n";
        return 2;
    }
    // load + describe + describe-in-context + create-instance (clips and params made here)
    std::unique_ptr<H::ImageEffect::Instance> instance(plugin->createInstance(gOptions.context, nullptr));
    if (!instance) {
        std::cerr << "test host: " << gOptions.effect << " could not be instantiated in " << gOptions.context << "\n";
        return 2;
    }
    OfxStatus status = instance->createInstanceAction();
    if (!ok(status)) return std::cerr << "test host: create instance: " << statusName(status) << "\n", 2;
    if (!instance->getClipPreferences()) return std::cerr << "test host: clip preferences failed\n", 2;

    const OfxPointD scale{gOptions.scale, gOptions.scale};
    status = instance->beginRenderAction(0, 0, 1, false, scale, false, false);
    if (!ok(status)) return std::cerr << "test host: begin sequence: " << statusName(status) << "\n", 2;

    const std::vector<OfxRectI> tiles = tilesOf(gOptions.window, gOptions.tile);
    std::vector<double> times;
    std::atomic<int> failures{0};
    std::atomic<OfxStatus> firstFailure{kOfxStatOK};
    for (int r = 0; r < gOptions.repeat; ++r) {
        std::atomic<size_t> next{0};
        const auto start = std::chrono::steady_clock::now();
        std::vector<std::thread> workers;
        for (int t = 0; t < gOptions.threads; ++t) {
            workers.emplace_back([&] {
                for (size_t i = next++; i < tiles.size(); i = next++) {
                    const OfxStatus s = instance->renderAction(0, kOfxImageFieldNone, tiles[i], scale, false, false, false);
                    if (s != kOfxStatOK) {
                        OfxStatus expected = kOfxStatOK;
                        firstFailure.compare_exchange_strong(expected, s);
                        ++failures;
                    }
                }
            });
        }
        for (auto& w : workers) w.join();
        times.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
    }
    instance->endRenderAction(0, 0, 1, false, scale, false, false);
    if (failures > 0) {
        std::cerr << "test host: render failed on " << failures << " tile render(s): " << statusName(firstFailure) << "\n";
        instance.reset();
        return 2;
    }
    std::sort(times.begin(), times.end());
    // With --repeat: a copy of the first input's bytes into a fresh buffer on two threads, the
    // memory-bandwidth floor in this process.
    if (gOptions.repeat > 1 && !gOptions.inputs.empty()) {
        const Buffer& from = gImages[gOptions.inputs.begin()->first];
        std::vector<float> to(from.pixels.size(), 0.0f);
        std::vector<double> copies;
        for (int r = 0; r < gOptions.repeat; ++r) {
            const auto start = std::chrono::steady_clock::now();
            const size_t half = from.pixels.size() / 2;
            std::thread other([&] { std::copy(from.pixels.begin() + half, from.pixels.end(), to.begin() + half); });
            std::copy(from.pixels.begin(), from.pixels.begin() + half, to.begin());
            other.join();
            copies.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
        }
        std::sort(copies.begin(), copies.end());
        std::cout << "copy of one input's bytes: median " << copies[copies.size() / 2] << " ms\n";
    }
    std::cout << "rendered " << tiles.size() << " tile(s) on " << gOptions.threads << " thread(s); median "
              << times[times.size() / 2] << " ms over " << times.size() << " render(s)\n";
    if (!gOptions.out.empty()) saveRaw(gOptions.out, output);
    instance.reset();
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    try {
        parseArguments(argc, argv);
        const int status = run();
        H::PluginCache::clearPluginCache();
        return status;
    } catch (const std::exception& e) {
        std::cerr << "test host: " << e.what() << "\n";
        return 1;
    }
}
