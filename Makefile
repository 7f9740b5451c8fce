# tulip: `make demo` and `make test` do everything on a fresh Debian 12 machine.
SHELL := /bin/bash
BUILD ?= build
JOBS ?= $(shell nproc)
CMAKE_FLAGS ?=
ifeq ($(SANITIZE),1)
CMAKE_FLAGS += -DTULIP_SANITIZE=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo
# LibTorch's own zip reader leaks when it refuses a corrupt archive (fuzz/lsan.supp).
export LSAN_OPTIONS ?= suppressions=$(CURDIR)/fuzz/lsan.supp:print_suppressions=0
export UBSAN_OPTIONS ?= print_stacktrace=1
endif

# Debian packages the project needs (see README).
PACKAGES = cmake g++ make libtorch-dev libopenblas0-openmp libnanoflann-dev libpng-dev libyaml-cpp-dev \
           libcli11-dev nlohmann-json3-dev libgtest-dev libgloo-dev libdnnl-dev pcl-tools libpcap-dev \
           pybind11-dev python3-dev python3-numpy python3-pytest python3-torch chromium
# `make fuzz` only: clang with libFuzzer and the sanitizer runtimes.
FUZZ_PACKAGES = clang libclang-rt-14-dev

.PHONY: deps install-packages build python test test-fast fuzz demo bench clean format

deps:
	@$(MAKE) --no-print-directory install-packages NEED="$(PACKAGES)"

install-packages:
	@missing=$$(for p in $(NEED); do dpkg-query -W -f='$${Status}\n' $$p 2>/dev/null | grep -q "install ok installed" || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing:" $$missing; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing >/dev/null || exit 1; \
	fi

$(BUILD)/CMakeCache.txt:
	cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release $(CMAKE_FLAGS)

build: deps $(BUILD)/CMakeCache.txt
	cmake --build $(BUILD) -j $(JOBS)

# `import tulip` into $(BUILD)/python (also part of `make build`).
python: deps $(BUILD)/CMakeCache.txt
	cmake --build $(BUILD) -j $(JOBS) --target tulip_py

# A skipped test is a failed one here: nothing may skip and pass.
CTEST = cd $(BUILD) && ctest --output-on-failure -j $(JOBS)
CHECK_SKIPS = if grep -q '\*\*\*Skipped' $(BUILD)/ctest.log; then echo "error: tests were skipped (see above)"; exit 1; fi

test: build
	set -o pipefail; $(CTEST) 2>&1 | tee ctest.log
	@$(CHECK_SKIPS)

# The fast tier (a couple of minutes): everything but training, DDP, signals and the demo.
test-fast: build
	set -o pipefail; $(CTEST) -L fast 2>&1 | tee ctest.log
	@$(CHECK_SKIPS)

# The demo needs only the CLI, not the test binaries.
demo: deps $(BUILD)/CMakeCache.txt
	cmake --build $(BUILD) -j $(JOBS) --target tulip_front
	$(BUILD)/tulip demo

# libFuzzer harnesses of every reader of user bytes, FUZZ_SECONDS each
# (fuzz/README.md); fails on any finding.
FUZZ_SECONDS ?= 60
FUZZ_BUILD ?= build-fuzz
fuzz: deps
	@$(MAKE) --no-print-directory install-packages NEED="$(FUZZ_PACKAGES)"
	cmake -S fuzz -B $(FUZZ_BUILD) -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_COMPILER=clang++ >/dev/null
	cmake --build $(FUZZ_BUILD) -j $(JOBS)
	fuzz/run.sh $(FUZZ_BUILD) $(FUZZ_SECONDS)

bench: build
	$(BUILD)/tulip bench all

format:
	clang-format -i $$(git ls-files '*.cpp' '*.h')

clean:
	rm -rf $(BUILD)
