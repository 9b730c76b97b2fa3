# Builds the OpenSubdiv reference harness against the system library.
# Needs Debian/Ubuntu `libosd-dev` (pulls libosdcpu3.5.0, libosdgpu3.5.0) and a C++14 compiler.
# recon/tests/opensubdiv.rs runs the same command itself at test time.
CXX ?= c++
CXXFLAGS ?= -std=c++14 -O1 -Wall

osd_harness: osd_harness.cpp
	$(CXX) $(CXXFLAGS) -o $@ $< -losdCPU

clean:
	rm -f osd_harness

.PHONY: clean
