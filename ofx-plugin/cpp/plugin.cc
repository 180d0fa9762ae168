// symlight OpenFX effects: the C++ shim on the official OFX C++ Support library.
//
// This file owns everything OFX (describing the effects, clips and parameters; fetching images and
// values; reporting errors through the host's message suite). Pixels are handed to the Rust core
// (src/lib.rs) as byte slices with a description; Rust errors arrive as rust::Error.
//
// Never take the host down: every render and clip-preference callback runs in `guarded`, which
// turns any C++ or Rust failure into kOfxStatFailed plus a persistent error message on the node.
// The Support library's own entry point (mainEntry) catches anything else. Rust code catches its
// own panics (catch_unwind) before they reach the cxx boundary.

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <sstream>
#include <string>
#include <vector>
#include <algorithm>

#include "ofxsImageEffect.h"
#include "rust/cxx.h"
#include "symlight-ofx/src/lib.rs.h"

namespace {

using namespace OFX;
namespace sl = symlight::ofx;

const char* const kRelightId = "org.symlight.Relight";
const char* const kRelightSolvedId = "org.symlight.RelightSolved";
const char* const kGrouping = "symlight";

// The defaults of the captured colours: a warm key and a cool fill, in the host's working space.
const double kWarm[3] = {1.0, 0.62, 0.32};
const double kCool[3] = {0.32, 0.55, 1.0};

// Report a failure on the node and make the action fail.
[[noreturn]] void fail(ImageEffect& effect, const std::string& why) {
    const std::string message = "symlight: " + why;
    try {
        effect.setPersistentMessage(Message::eMessageError, "", message);
    } catch (...) {
        // A host without persistent messages (message suite V1 only): a plain message.
        try {
            effect.sendMessage(Message::eMessageError, "", message);
        } catch (...) {
        }
    }
    throwSuiteStatusException(kOfxStatFailed);
}

// Clear an earlier failure's message, where the host has persistent messages at all (the
// message suite V2 is optional since OFX 1.2; without it a render must still succeed).
void clearMessage(ImageEffect& effect) {
    try {
        effect.clearPersistentMessage();
    } catch (...) {
    }
}

// Run an action body; anything thrown becomes a reported kOfxStatFailed.
template <class Body>
void guarded(ImageEffect& effect, Body body) {
    std::string why;
    try {
        body();
        return;
    } catch (const rust::Error& e) {
        why = e.what();
    } catch (const OFX::Exception::Suite& e) {
        why = std::string("the host refused a request: ") + e.what();
    } catch (const std::bad_alloc&) {
        why = "out of memory";
    } catch (const std::exception& e) {
        why = e.what();
    } catch (...) {
        why = "unknown error";
    }
    fail(effect, why);
}

sl::Depth depthOf(BitDepthEnum depth) {
    switch (depth) {
        case eBitDepthUByte: return sl::Depth::Byte;
        case eBitDepthUShort: return sl::Depth::Short;
        case eBitDepthHalf: return sl::Depth::Half;
        case eBitDepthFloat: return sl::Depth::Float;
        default: throw std::runtime_error("an image has a pixel depth that is not byte, short, half or float");
    }
}

std::size_t channelBytes(sl::Depth depth) {
    return depth == sl::Depth::Byte ? 1 : depth == sl::Depth::Float ? 4 : 2;
}

uint32_t componentsOf(PixelComponentEnum components) {
    switch (components) {
        case ePixelComponentRGBA: return 4;
        case ePixelComponentRGB: return 3;
        case ePixelComponentAlpha: return 1;
        default: return 0;
    }
}

// An image's memory as the Rust side wants it: a description and the bytes from the lowest
// address (rows run downwards in memory when rowBytes is negative).
struct Layout {
    sl::ImageDesc desc{};
    std::ptrdiff_t first = 0;  // from the lowest address to pixel (x1, y1)
    std::size_t span = 0;      // bytes from the lowest address to the end of the last pixel
};

Layout layoutOf(const Image* image) {
    Layout layout;
    sl::ImageDesc& d = layout.desc;
    d.present = false;
    d.depth = sl::Depth::Float;
    if (!image || !image->getPixelData()) return layout;
    const OfxRectI b = image->getBounds();
    d.present = true;
    d.x1 = b.x1;
    d.y1 = b.y1;
    d.x2 = b.x2;
    d.y2 = b.y2;
    d.row_bytes = image->getRowBytes();
    d.components = componentsOf(image->getPixelComponents());
    d.depth = depthOf(image->getPixelDepth());
    d.origin = 0;
    if (b.x2 <= b.x1 || b.y2 <= b.y1 || d.components == 0) return layout;  // Rust names the problem
    const int64_t height = b.y2 - b.y1;
    const int64_t stride = d.row_bytes < 0 ? -d.row_bytes : d.row_bytes;
    const int64_t widthBytes = int64_t(b.x2 - b.x1) * d.components * channelBytes(d.depth);
    layout.first = d.row_bytes < 0 ? stride * (height - 1) : 0;
    layout.span = std::size_t(stride * (height - 1) + widthBytes);
    d.origin = std::size_t(layout.first);
    return layout;
}

struct InView {
    sl::ImageDesc desc;
    rust::Slice<const uint8_t> bytes;
};

struct OutView {
    sl::ImageDesc desc;
    rust::Slice<uint8_t> bytes;
};

InView inView(const Image* image) {
    const Layout l = layoutOf(image);
    if (!l.desc.present) return {l.desc, {}};
    const uint8_t* data = static_cast<const uint8_t*>(image->getPixelData());
    return {l.desc, rust::Slice<const uint8_t>(data - l.first, l.span)};
}

OutView outView(Image* image) {
    const Layout l = layoutOf(image);
    if (!l.desc.present) return {l.desc, {}};
    uint8_t* data = static_cast<uint8_t*>(image->getPixelData());
    return {l.desc, rust::Slice<uint8_t>(data - l.first, l.span)};
}

sl::Window windowOf(const OfxRectI& w) {
    sl::Window window;
    window.x1 = w.x1;
    window.y1 = w.y1;
    window.x2 = w.x2;
    window.y2 = w.y2;
    return window;
}

std::string describeRect(const OfxRectD& r) {
    std::ostringstream s;
    s << (r.x2 - r.x1) << "×" << (r.y2 - r.y1) << " at (" << r.x1 << ", " << r.y1 << ")";
    return s.str();
}

// The parameters one fixture's new light is made of.
struct LightParams {
    RGBParam* colour;
    DoubleParam* gain;
    BooleanParam* mute;

    LightParams(ImageEffect& effect, int fixture) {
        const std::string n = std::to_string(fixture);
        colour = effect.fetchRGBParam("colour" + n);
        gain = effect.fetchDoubleParam("gain" + n);
        mute = effect.fetchBooleanParam("mute" + n);
    }

    sl::Light at(double time) const {
        double r, g, b;
        colour->getValueAtTime(time, r, g, b);
        sl::Light light;
        light.colour = {{float(r), float(g), float(b)}};
        light.gain = float(gain->getValueAtTime(time));
        light.mute = mute->getValueAtTime(time);
        return light;
    }
};

std::array<float, 3> rgbAt(RGBParam* param, double time) {
    double r, g, b;
    param->getValueAtTime(time, r, g, b);
    return {{float(r), float(g), float(b)}};
}

// A clip's image at a time, which must be present and at the render's scale.
std::unique_ptr<Image> fetch(ImageEffect& effect, Clip* clip, const RenderArguments& args, bool required) {
    const std::string name = clip->name();
    if (!clip->isConnected()) {
        if (required) fail(effect, "the " + name + " clip is not connected");
        return nullptr;
    }
    std::unique_ptr<Image> image(clip->fetchImage(args.time));
    if (!image) fail(effect, "the " + name + " clip gave no image at this frame");
    const OfxPointD scale = image->getRenderScale();
    if (scale.x != args.renderScale.x || scale.y != args.renderScale.y) {
        fail(effect, "the " + name + " clip's image is at a different render scale from the output's");
    }
    return image;
}

std::unique_ptr<Image> fetchOutput(ImageEffect& effect, Clip* clip, const RenderArguments& args) {
    std::unique_ptr<Image> image(clip->fetchImage(args.time));
    if (!image) fail(effect, "the host gave no output image to render into");
    return image;
}

void defineLightParams(ImageEffectDescriptor& desc, int fixture, const double defaults[3], PageParamDescriptor* page) {
    const std::string n = std::to_string(fixture);
    RGBParamDescriptor* colour = desc.defineRGBParam("colour" + n);
    colour->setLabels("Colour " + n, "Colour " + n, "Fixture " + n + " colour");
    colour->setHint("The new colour of fixture " + n + ", in the working space.");
    colour->setDefault(defaults[0], defaults[1], defaults[2]);
    DoubleParamDescriptor* gain = desc.defineDoubleParam("gain" + n);
    gain->setLabels("Gain " + n, "Gain " + n, "Fixture " + n + " gain");
    gain->setHint("An intensity multiplier on fixture " + n + "'s colour.");
    gain->setDefault(1.0);
    gain->setRange(0.0, 1e6);
    gain->setDisplayRange(0.0, 4.0);
    BooleanParamDescriptor* mute = desc.defineBooleanParam("mute" + n);
    mute->setLabels("Mute " + n, "Mute " + n, "Mute fixture " + n);
    mute->setHint("Remove fixture " + n + "'s light.");
    mute->setDefault(false);
    if (page) {
        page->addChild(*colour);
        page->addChild(*gain);
        page->addChild(*mute);
    }
}

void describeCommon(ImageEffectDescriptor& desc, const char* label, const char* about) {
    desc.setLabels(label, label, label);
    desc.setPluginGrouping(kGrouping);
    desc.setPluginDescription(about);
    desc.addSupportedBitDepth(eBitDepthFloat);
    desc.addSupportedBitDepth(eBitDepthHalf);
    desc.addSupportedBitDepth(eBitDepthUShort);
    desc.addSupportedBitDepth(eBitDepthUByte);
    desc.setSingleInstance(false);
    desc.setHostFrameThreading(false);  // rows are rendered in parallel by the plugin itself
    desc.setRenderThreadSafety(eRenderFullySafe);  // no shared mutable state: every render is independent
    desc.setSupportsMultiResolution(true);  // per-pixel arithmetic: any render scale
    desc.setSupportsTiles(true);
    desc.setTemporalClipAccess(false);
    desc.setRenderTwiceAlways(false);
    desc.setSupportsMultipleClipPARs(false);
    desc.setSupportsMultipleClipDepths(true);
}

ClipDescriptor* defineImageClip(ImageEffectDescriptor& desc, const char* name, bool optional) {
    ClipDescriptor* clip = desc.defineClip(name);
    clip->addSupportedComponent(ePixelComponentRGBA);
    clip->addSupportedComponent(ePixelComponentRGB);
    clip->setTemporalClipAccess(false);
    clip->setSupportsTiles(true);
    clip->setOptional(optional);
    clip->setIsMask(false);
    return clip;
}

// ---------------------------------------------------------------------------------------------
// org.symlight.Relight: CaptureA + CaptureB (+ Ambient) → relit, β or reflectance.

class RelightEffect : public ImageEffect {
public:
    explicit RelightEffect(OfxImageEffectHandle handle)
        : ImageEffect(handle),
          output_(fetchClip(kOfxImageEffectOutputClipName)),
          a_(fetchClip("CaptureA")),
          b_(fetchClip("CaptureB")),
          ambient_(fetchClip("Ambient")),
          captured1_(fetchRGBParam("capturedColour1")),
          captured2_(fetchRGBParam("capturedColour2")),
          light1_(*this, 1),
          light2_(*this, 2),
          mode_(fetchChoiceParam("output")),
          working_(fetchChoiceParam("workingPrimaries")),
          capture_(fetchChoiceParam("capturePrimaries")) {}

    void render(const RenderArguments& args) override {
        guarded(*this, [&] {
            std::unique_ptr<Image> a = fetch(*this, a_, args, true);
            std::unique_ptr<Image> b = fetch(*this, b_, args, true);
            std::unique_ptr<Image> ambient = fetch(*this, ambient_, args, false);
            checkSameFormat(args.time);
            std::unique_ptr<Image> out = fetchOutput(*this, output_, args);
            sl::RelightParams params;
            params.captured1 = rgbAt(captured1_, args.time);
            params.captured2 = rgbAt(captured2_, args.time);
            params.light1 = light1_.at(args.time);
            params.light2 = light2_.at(args.time);
            int mode = 0;
            mode_->getValueAtTime(args.time, mode);
            params.output = uint32_t(mode);
            int working = 0, capture = 0;
            working_->getValueAtTime(args.time, working);
            capture_->getValueAtTime(args.time, capture);
            params.working_primaries = uint32_t(working);
            params.capture_primaries = uint32_t(capture);
            const InView va = inView(a.get()), vb = inView(b.get()), vambient = inView(ambient.get());
            OutView vout = outView(out.get());
            sl::render_relight(params, windowOf(args.renderWindow), va.desc, va.bytes, vb.desc, vb.bytes,
                               vambient.desc, vambient.bytes, vout.desc, vout.bytes);
            clearMessage(*this);
        });
    }

    void getClipPreferences(ClipPreferencesSetter& prefs) override {
        int mode = 0;
        mode_->getValue(mode);
        // Relit light and β are opaque images; reflectance carries β of fixture 1 in alpha,
        // which is data, not coverage.
        prefs.setOutputPremultiplication(mode == 2 ? eImageUnPreMultiplied : eImageOpaque);
    }

private:
    // The pair (and the dark frame) must be one format: the solve is per pixel.
    void checkSameFormat(double time) {
        const OfxRectD a = a_->getRegionOfDefinition(time);
        for (Clip* other : {b_, ambient_}) {
            if (!other->isConnected()) continue;
            const OfxRectD o = other->getRegionOfDefinition(time);
            if (o.x1 != a.x1 || o.y1 != a.y1 || o.x2 != a.x2 || o.y2 != a.y2) {
                fail(*this, "CaptureA is " + describeRect(a) + " but " + other->name() + " is " + describeRect(o) +
                                ": the frames of a capture must be one format from a locked camera");
            }
        }
    }

    Clip *output_, *a_, *b_, *ambient_;
    RGBParam *captured1_, *captured2_;
    LightParams light1_, light2_;
    ChoiceParam* mode_;
    ChoiceParam *working_, *capture_;
};

class RelightFactory : public PluginFactoryHelper<RelightFactory> {
public:
    RelightFactory() : PluginFactoryHelper<RelightFactory>(kRelightId, 1, 0) {}

    void describe(ImageEffectDescriptor& desc) override {
        describeCommon(desc, "Relight (symlight)",
                       "Relight a symmetric-lighting pair: CaptureA and CaptureB are the same locked-off shot with the "
                       "two fixtures' colours swapped (Lindsay & Agu, ISVC 2014). Per pixel it solves each fixture's "
                       "share of the light and the reflectance, and renders the shot under new fixture colours, gains "
                       "or with a fixture removed. Works in the host's working space (scene-linear).");
        desc.addSupportedContext(eContextGeneral);
    }

    void describeInContext(ImageEffectDescriptor& desc, ContextEnum) override {
        defineImageClip(desc, "CaptureA", false);
        defineImageClip(desc, "CaptureB", false);
        defineImageClip(desc, "Ambient", true);
        ClipDescriptor* out = desc.defineClip(kOfxImageEffectOutputClipName);
        out->addSupportedComponent(ePixelComponentRGBA);
        out->addSupportedComponent(ePixelComponentRGB);
        out->setSupportsTiles(true);

        PageParamDescriptor* page = desc.definePageParam("Controls");
        const double* defaults[2] = {kWarm, kCool};
        for (int i = 1; i <= 2; ++i) {
            const std::string n = std::to_string(i);
            RGBParamDescriptor* captured = desc.defineRGBParam("capturedColour" + n);
            captured->setLabels("Captured colour " + n, "Captured " + n, "Captured colour of fixture " + n);
            captured->setHint("The colour fixture " + n + " had in CaptureA (CaptureB has the two swapped), in the "
                              "capture primaries (the working space unless Capture primaries says otherwise).");
            captured->setDefault(defaults[i - 1][0], defaults[i - 1][1], defaults[i - 1][2]);
            page->addChild(*captured);
        }
        for (int i = 1; i <= 2; ++i) defineLightParams(desc, i, defaults[i - 1], page);
        ChoiceParamDescriptor* output = desc.defineChoiceParam("output");
        output->setLabels("Output", "Output", "Output");
        output->setHint("relit: the shot under the new lights. beta: fixture 1's share in red, fixture 2's in green. "
                        "reflectance: the lighting-free image in RGB with fixture 1's share in alpha (what RelightSolved "
                        "reads).");
        output->appendOption("relit");
        output->appendOption("beta");
        output->appendOption("reflectance");
        output->setDefault(0);
        output->setAnimates(false);
        page->addChild(*output);
        // The physics is per sensor channel: solve where the captured colours were measured.
        ChoiceParamDescriptor* working = desc.defineChoiceParam("workingPrimaries");
        working->setLabels("Working primaries", "Working", "Working primaries");
        working->setHint("The comp's scene-linear working space (the inputs, the new colours and the output are in it).");
        for (const rust::String& option : sl::working_primaries_options()) working->appendOption(std::string(option));
        working->setDefault(0);
        working->setAnimates(false);
        page->addChild(*working);
        ChoiceParamDescriptor* capture = desc.defineChoiceParam("capturePrimaries");
        capture->setLabels("Capture primaries", "Capture", "Capture primaries");
        capture->setHint("The linear space the captured colours were measured in, usually the camera's native gamut: "
                         "the pair is solved and relit there (matrices from the spaces' primaries), the result "
                         "converted back. The reflectance output stays in it.");
        for (const rust::String& option : sl::capture_primaries_options()) capture->appendOption(std::string(option));
        capture->setDefault(0);
        capture->setAnimates(false);
        page->addChild(*capture);
    }

    ImageEffect* createInstance(OfxImageEffectHandle handle, ContextEnum) override { return new RelightEffect(handle); }
};

// ---------------------------------------------------------------------------------------------
// org.symlight.RelightSolved: Source (reflectance RGB, β₁ alpha) → relit.

constexpr int kMaxSolvedFixtures = 5;
const double kNeutral[3] = {1.0, 1.0, 1.0};

const double* defaultColour(int fixture) { return fixture == 1 ? kWarm : fixture == 2 ? kCool : kNeutral; }

class RelightSolvedEffect : public ImageEffect {
public:
    explicit RelightSolvedEffect(OfxImageEffectHandle handle)
        : ImageEffect(handle),
          output_(fetchClip(kOfxImageEffectOutputClipName)),
          source_(fetchClip(kOfxImageEffectSimpleSourceClipName)),
          betas_(fetchClip("Betas")),
          ambient_(fetchClip("Ambient")),
          separated1_(fetchClip("Light1")),
          separated2_(fetchClip("Light2")),
          fixtures_(fetchChoiceParam("fixtures")),
          ambientGain_(fetchDoubleParam("ambientGain")) {
        for (int i = 1; i <= kMaxSolvedFixtures; ++i) lights_.emplace_back(*this, i);
        showFixtures();
    }

    void render(const RenderArguments& args) override {
        guarded(*this, [&] {
            const int n = fixtureCount(args.time);
            std::vector<sl::Light> lights;
            for (int i = 0; i < n; ++i) lights.push_back(lights_[i].at(args.time));
            if (separated1_->isConnected() != separated2_->isConnected()) {
                fail(*this, "connect both Light1 and Light2 (the solved EXR's light.<fixture> layers), or neither");
            }
            if (separated1_->isConnected()) {
                if (n != 2) fail(*this, "Light1 and Light2 relight two fixtures: set Fixtures to 2, or disconnect them");
                // The separated lights carry everything: Source is not read.
                std::unique_ptr<Image> x1 = fetch(*this, separated1_, args, true);
                std::unique_ptr<Image> x2 = fetch(*this, separated2_, args, true);
                std::unique_ptr<Image> out = fetchOutput(*this, output_, args);
                const InView v1 = inView(x1.get()), v2 = inView(x2.get());
                OutView vout = outView(out.get());
                sl::render_relight_lights(lights[0], lights[1], windowOf(args.renderWindow), v1.desc, v1.bytes,
                                          v2.desc, v2.bytes, vout.desc, vout.bytes);
            } else {
                std::unique_ptr<Image> source = fetch(*this, source_, args, true);
                std::unique_ptr<Image> betas = fetch(*this, betas_, args, false);
                std::unique_ptr<Image> ambient = fetch(*this, ambient_, args, false);
                std::unique_ptr<Image> out = fetchOutput(*this, output_, args);
                const InView vs = inView(source.get()), vb = inView(betas.get()), va = inView(ambient.get());
                OutView vout = outView(out.get());
                const float gain = float(ambientGain_->getValueAtTime(args.time));
                sl::render_relight_solved(rust::Slice<const sl::Light>(lights.data(), lights.size()), gain,
                                          windowOf(args.renderWindow), vs.desc, vs.bytes, vb.desc, vb.bytes, va.desc,
                                          va.bytes, vout.desc, vout.bytes);
            }
            clearMessage(*this);
        });
    }

    void changedParam(const InstanceChangedArgs&, const std::string& name) override {
        if (name == "fixtures") showFixtures();
    }

    void getClipPreferences(ClipPreferencesSetter& prefs) override {
        // Alpha in is β (data); alpha out is 1.
        prefs.setOutputPremultiplication(eImageOpaque);
    }

private:
    int fixtureCount(double time) const {
        int choice = 0;
        fixtures_->getValueAtTime(time, choice);
        return std::min(std::max(choice + 2, 2), kMaxSolvedFixtures);
    }

    // Only the fixtures present show their colour, gain and mute (a host that cannot hide
    // parameters shows them all).
    void showFixtures() {
        const int n = fixtureCount(0.0);
        for (int i = 0; i < kMaxSolvedFixtures; ++i) {
            try {
                lights_[i].colour->setIsSecret(i >= n);
                lights_[i].gain->setIsSecret(i >= n);
                lights_[i].mute->setIsSecret(i >= n);
            } catch (...) {
            }
        }
    }

    Clip *output_, *source_, *betas_, *ambient_, *separated1_, *separated2_;
    ChoiceParam* fixtures_;
    DoubleParam* ambientGain_;
    std::vector<LightParams> lights_;
};

class RelightSolvedFactory : public PluginFactoryHelper<RelightSolvedFactory> {
public:
    RelightSolvedFactory() : PluginFactoryHelper<RelightSolvedFactory>(kRelightSolvedId, 1, 0) {}

    void describe(ImageEffectDescriptor& desc) override {
        describeCommon(desc, "RelightSolved (symlight)",
                       "Relight a solved symmetric-lighting capture (2 to 5 fixtures). Source holds the reflectance "
                       "in RGB (the solved EXR's reflectance layer) and, for two fixtures, fixture 1's share of the "
                       "light (beta) in alpha. For more fixtures connect Betas: beta of fixtures 1-4 in its RGBA "
                       "(a fifth fixture takes the rest). Connect Ambient (the solved EXR's ambient layer) to add the "
                       "dark frame back as `symlight relight` does. `symlight nuke SOLVED.exr` writes this wiring with "
                       "the captured colours filled in. Where the solve kept each fixture's separated light "
                       "(light.<fixture>.R/G/B), connect them to Light1 and Light2 (two fixtures) instead.");
        desc.addSupportedContext(eContextFilter);
        desc.addSupportedContext(eContextGeneral);
    }

    void describeInContext(ImageEffectDescriptor& desc, ContextEnum) override {
        ClipDescriptor* source = defineImageClip(desc, kOfxImageEffectSimpleSourceClipName, false);
        source->setOptional(false);
        defineImageClip(desc, "Betas", true);
        defineImageClip(desc, "Ambient", true);
        defineImageClip(desc, "Light1", true);
        defineImageClip(desc, "Light2", true);
        ClipDescriptor* out = desc.defineClip(kOfxImageEffectOutputClipName);
        out->addSupportedComponent(ePixelComponentRGBA);
        out->addSupportedComponent(ePixelComponentRGB);
        out->setSupportsTiles(true);
        PageParamDescriptor* page = desc.definePageParam("Controls");
        ChoiceParamDescriptor* fixtures = desc.defineChoiceParam("fixtures");
        fixtures->setLabels("Fixtures", "Fixtures", "Fixtures");
        fixtures->setHint("How many fixtures the capture has: 2 (beta of fixture 1 in Source's alpha), or 3 to 5 "
                          "(beta of fixtures 1-4 in the Betas clip's RGBA).");
        for (int i = 2; i <= kMaxSolvedFixtures; ++i) fixtures->appendOption(std::to_string(i) + " fixtures");
        fixtures->setDefault(0);
        fixtures->setAnimates(false);
        page->addChild(*fixtures);
        for (int i = 1; i <= kMaxSolvedFixtures; ++i) defineLightParams(desc, i, defaultColour(i), page);
        DoubleParamDescriptor* ambient = desc.defineDoubleParam("ambientGain");
        ambient->setLabels("Ambient gain", "Ambient", "Ambient gain");
        ambient->setHint("A multiplier on the Ambient clip (the dark frame) added back; 0 leaves it out.");
        ambient->setDefault(1.0);
        ambient->setRange(0.0, 1e6);
        ambient->setDisplayRange(0.0, 4.0);
        page->addChild(*ambient);
    }

    ImageEffect* createInstance(OfxImageEffectHandle handle, ContextEnum) override {
        return new RelightSolvedEffect(handle);
    }
};

}  // namespace

namespace OFX {
namespace Plugin {
void getPluginIDs(PluginFactoryArray& ids) {
    static RelightFactory relight;
    static RelightSolvedFactory solved;
    ids.push_back(&relight);
    ids.push_back(&solved);
}
}  // namespace Plugin
}  // namespace OFX
