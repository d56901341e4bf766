# Thin driver: dependencies, configure, build, test, bench.
# Every target that builds first runs scripts/deps.sh, which installs the
# Debian packages (as root) or prints the apt-get line to run.
BUILD ?= build
ASAN_BUILD ?= build-asan
JOBS ?= $(shell nproc)
CMAKE_ARGS ?=

.PHONY: all deps configure build test test-asan bench bench-gpu bench-variants clean format

all: build

deps:
	@bash scripts/deps.sh

$(BUILD)/CMakeCache.txt: | deps
	cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release $(CMAKE_ARGS)

configure: deps $(BUILD)/CMakeCache.txt

build: configure
	cmake --build $(BUILD) -j $(JOBS)

# The whole suite on the optimised build, then the unit tests again under
# AddressSanitizer + UndefinedBehaviorSanitizer.
test: build test-asan
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)

test-asan: deps
	cmake -S . -B $(ASAN_BUILD) -DCMAKE_BUILD_TYPE=Debug -DEDBENCH_SANITIZE=ON -DEDBENCH_CUDA=OFF $(CMAKE_ARGS)
	cmake --build $(ASAN_BUILD) -j $(JOBS)
	cd $(ASAN_BUILD) && ASAN_OPTIONS=detect_leaks=1 ctest --output-on-failure -j $(JOBS) -L unit

# Main job: generate the teddy, fit it, write results/ and a plot.
bench: build
	bash scripts/bench_cpu.sh $(BUILD)/edbench

bench-gpu: build
	bash scripts/bench_gpu.sh $(BUILD)/edbench

# Descent variants (exact/inexact twins, eta, dual step, gamma, refresh, regrow), one thread,
# BENCH_VARIANTS_TIME seconds per fit (default 60), into results/bench-variants/
# (BENCH_VARIANTS_GROUPS, BENCH_VARIANTS_JOBS: see scripts/bench_variants.sh).
bench-variants: build
	bash scripts/bench_variants.sh $(BUILD)/edbench

.PHONY: bench-sqp
bench-sqp: build
	bash scripts/bench_sqp.sh $(BUILD)/edbench

# Samples across MPI ranks: the skull (168 samples) at 1, 2, 4, 8 ranks,
# s/iter and parallel efficiency, into results/bench-mpi/table.md
# (BENCH_MPI_* in scripts/bench_mpi.sh pick ranks, size, method).
.PHONY: bench-mpi
bench-mpi: build
	bash scripts/bench_mpi.sh $(BUILD)/edbench

# The discrepancy loop's acceptance matrix (each effect on a small teddy,
# mooney on a cube, then clean data for 5 seeds), into results/effects/table.md.
.PHONY: check-effects
check-effects: build
	bash scripts/check_effects.sh $(BUILD)/edbench

format:
	clang-format -i $$(git ls-files '*.c' '*.h' '*.cu' '*.cuh')

clean:
	rm -rf $(BUILD) $(ASAN_BUILD)
