# molod: every target sets up .venv itself (Python 3.11, pinned in requirements.txt).
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-$(shell sha1sum requirements.txt | cut -c1-12)
BUILD := build

.PHONY: demo test test-fast bench-preprocess bench-render bench-surface bench-effects bench-colour bench-levels bench-stability bench-popping bench-scale bench-scale-1080p bench-gpu bench-look extension gui-test clean

$(STAMP): requirements.txt
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	touch $@

# make demo                       the embedded synthetic capsid (~1M atoms, offline), by
#                                 chain with AO and edges (the defaults): spheres and surface
#                                 side by side in build/demo.png
# make demo FILE=x.cif ASSEMBLY=1  any supported structure file
demo: $(STAMP)
	@mkdir -p $(BUILD)
ifdef FILE
	$(PY) -m preprocess build "$(FILE)" -o $(BUILD)/demo.lod $(if $(ASSEMBLY),--assembly $(ASSEMBLY))
else
	$(PY) -m preprocess demo -o $(BUILD)/demo.lod
endif
	$(PY) -m molod_addon render $(BUILD)/demo.lod -o $(BUILD)/demo-spheres.png --width 640 --height 720 --style spheres --stats $(BUILD)/demo.json
	$(PY) -m molod_addon render $(BUILD)/demo.lod -o $(BUILD)/demo-surface.png --width 640 --height 720 --style surface
	$(PY) tools/side_by_side.py $(BUILD)/demo-spheres.png $(BUILD)/demo-surface.png -o $(BUILD)/demo.png
	@echo "demo: the level-of-detail file is $(BUILD)/demo.lod, the picture $(abspath $(BUILD)/demo.png) (spheres left, surface right)"

# The whole suite, with the 25 slowest tests listed at the end.
test: $(STAMP)
	$(PY) -m pytest -q --durations=25 tests

# The logic without Blender (tests/core, tests/preprocess) less the slow tests: under a minute.
test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow" --durations=10 tests/core tests/preprocess

# Build times, peak memory, open cost and the clustering-method table; the build on Dask
# (a 2-worker cluster) against 2 local processes for 1sva and 1M4X flattened: the client's
# stages, the peak memory of client, scheduler and each worker, and the scaling model for
# 10^9 atoms; the out-of-core build of a synthetic crowd of 10^8 distinct atoms within 2 GB
# against the in-memory build (--only outofcore: some 45 min on 2 cores); CSV + PNG in
# bench/results (`bench/bench_preprocess.py --only dask`: one part).
bench-preprocess: $(STAMP)
	$(PY) bench/bench_preprocess.py --out bench/results

# Frame time and points drawn against image error (SSIM, PSNR, silhouette IoU, depth) for
# 1sva, 1M4X and the demo at 1920x1080 in every LOD mode (Auto at 0.5-8 px, Frame rate), at
# 1 spp and 2x2 supersampling, against converged (supersampled level-0) references cached in
# build/bench/references, and against 1-spp level 0; render.csv, render_convergence.csv and
# render.png in bench/results. Hours on a 2-core llvmpipe machine; --only NAME for one set.
bench-render: $(STAMP)
	$(PY) bench/bench_render.py --out bench/results

# The Gaussian surface: depth error against the exact surface for each sharpness and influence
# cut-off, and frame time against the spheres; CSV + PNG in bench/results.
bench-surface: $(STAMP)
	$(PY) bench/bench_surface.py --out bench/results

# Depth of field against a 64-sample thin-lens reference, ambient occlusion against object
# space, AO across levels, and each effect's cost; CSV + PNG in bench/results.
bench-effects: $(STAMP)
	$(PY) bench/bench_effects.py --out bench/results

# The colour of coarse levels against level 0 (1sva by element, chain and residue, levels 0-4,
# the mean and the majority rule): ΔE of block colours, SSIM, PSNR; CSV + PNG in bench/results.
bench-colour: $(STAMP)
	$(PY) bench/bench_colour.py --out bench/results

# The radius of a coarse point: each --radius-rule on 1sva assembly 1, levels 1-4, by volume
# IoU against the atoms and SSIM / silhouette IoU against the converged reference (1920x1080),
# and the effect of level 1's 4096-atom blocks; then every fixed level, Auto and Distance of
# 1sva, 4V5A and 1M4X against the converged reference as the view moves back (480x270; the
# .lod files in build/bench: python -m preprocess build ... --assembly 1); CSV + PNG in
# bench/results.
bench-levels: $(STAMP)
	$(PY) bench/bench_levels.py --out bench/results
	$(PY) bench/bench_auto_levels.py --out bench/results

# Stability where methods fail: popping along a dolly and an orbit of 1sva and 1M4X (Auto and
# Distance against level 0), each clustering method's failures on real pages, Distance with
# thresholds outside the data and Frame rate under a noisy timer; CSV + PNG in bench/results.
bench-stability: $(STAMP)
	$(PY) bench/bench_stability.py --out bench/results

# The first picture's defaults: frame time and look (edge darkening, contrast, chroma) of
# the old defaults, each effect alone, by chain, and the new defaults on 1sva and 1M4X at
# 640x360 and 960x540 (1sva also 1920x1080) and the 64-copy lattice of 1M4X at 640x360;
# the edges as they were against now; CSV + PNG in bench/results, the README's figure in
# docs/images/first-picture.png. About 15 min on 2 cores (--no-lattice: 8 min).
bench-look: $(STAMP)
	$(PY) bench/bench_look.py --out bench/results

# Popping when copies turn whole: flights away from instanced 1M4X, a 2x2x2 lattice of it and
# 1f2n (Auto against a fixed level, and Auto's change of levels alone at each camera), the
# frames where a copy switches between per-page and whole drawing marked; popping.csv,
# popping_summary.csv and popping.png in bench/results. About 7 min on 2 cores.
bench-popping: $(STAMP)
	$(PY) bench/bench_popping.py --out bench/results

# Instanced against flattened assemblies (build, size, memory, frame time, the image
# difference) and lattices of 1M4X up to a billion atoms (--grid); CSV + PNG in bench/results.
bench-scale: $(STAMP)
	$(PY) bench/bench_scale.py --out bench/results

# The lattices of bench-scale at 1920x1080, without converged references (they would take
# hours on llvmpipe): scale_lattice_1920x1080*.csv and scale_1920x1080.png in bench/results.
# About 35 min on 2 cores.
bench-scale-1080p: $(STAMP)
	$(PY) bench/bench_scale.py --out $(BUILD)/bench/scale-1080p --parts lattice \
		--lattice-size 1920x1080 --reference-timeout 1
	cp $(BUILD)/bench/scale-1080p/scale_lattice.csv bench/results/scale_lattice_1920x1080.csv
	cp $(BUILD)/bench/scale-1080p/scale_lattice_summary.csv \
		bench/results/scale_lattice_1920x1080_summary.csv
	cp $(BUILD)/bench/scale-1080p/scale.png bench/results/scale_1920x1080.png

# The viewport path's frames per second on a GPU (1920x1080): 1sva, 1M4X and the 64-copy
# lattice of 1M4X, spheres and surface, with plan_ms and gpu_waits; gpu.csv in bench/results.
# On llvmpipe, `$(PY) bench/bench_gpu.py --quick` only checks that it runs.
bench-gpu: $(STAMP)
	$(PY) bench/bench_gpu.py --out bench/results

# Installable Blender extension zips, one per platform, in build/extension (wheels cached in
# build/wheels; the first run downloads them from PyPI). Validated with Blender's own tool.
extension: $(STAMP)
	$(PY) tools/build_extension.py

# The extension in a real Blender window (../shared/tools/blender-gui-rig.sh: Debian's Blender
# 4.3 under Xvfb, as root): builds the linux-x64 zip, installs it, imports 1f2n assembly 1,
# checks statistics and screenshots (build/gui/); then, in a second Blender, bad input, a
# cancelled import, a deleted .lod, a tiny GPU budget, undo/redo, F3, F12, save and reopen
# (build/gui/faults/); then, in a third, a billion-atom lattice of instanced 1M4X
# (build/gui/scale/). Skips, saying why, only when the rig cannot be set up. Not part of
# `make test`.
gui-test: $(STAMP)
	$(PY) tests/gui/run.py

clean:
	rm -rf $(BUILD) .pytest_cache
