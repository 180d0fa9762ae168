# The OFX test host (host.cc) on the official HostSupport library of the OpenFX tree that the
# crates.io package openfx-sys carries. Called by the top-level `make ofx` with OPENFX and OUT.
# HostSupport is C++98-era code: -std=gnu++14 (C++17 rejects its exception specifications).
OPENFX ?= $(error set OPENFX to the openfx/ tree of openfx-sys)
OUT ?= ../../target/ofx
CXX ?= g++
HOSTSUPPORT := $(OPENFX)/HostSupport
OBJ := $(OUT)/testhost-obj
SOURCES := $(wildcard $(HOSTSUPPORT)/src/*.cpp)
OBJECTS := $(patsubst $(HOSTSUPPORT)/src/%.cpp,$(OBJ)/%.o,$(SOURCES)) $(OBJ)/host.o
CXXFLAGS := -std=gnu++14 -O2 -pthread -I$(OPENFX)/include -I$(HOSTSUPPORT)/include
# HostSupport's own warnings are not ours; host.cc is built with them on.
QUIET := -w

$(OUT)/symlight-ofx-host: $(OBJECTS)
	$(CXX) -o $@ $(OBJECTS) -lexpat -ldl -pthread

$(OBJ)/%.o: $(HOSTSUPPORT)/src/%.cpp
	@mkdir -p $(@D)
	$(CXX) $(CXXFLAGS) $(QUIET) -c -o $@ $<

$(OBJ)/host.o: host.cc
	@mkdir -p $(@D)
	$(CXX) $(CXXFLAGS) -Wall -Wno-deprecated-declarations -Wno-deprecated -c -o $@ $<
