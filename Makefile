# ar_markers_correction — the two commands of the README:
#   make demo   set up, generate the bundled simulated runs, replay them, print the results
#   make test   set up and run every test (unit tests, lint, Noetic checks, launch checks, rostests)
# Debian's ROS lives in /usr/lib/python3/dist-packages for /usr/bin/python3: /usr/bin goes first.
SHELL := /bin/bash
export PATH := /usr/bin:/bin:/usr/sbin:/sbin:$(PATH)
PY    := /usr/bin/python3
WS    := $(CURDIR)/build_ws
SETUP := $(WS)/devel/setup.bash
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: all deps build test unit lint compat launch-check rostest demo bench clean

all: build

deps:
	@.ci/install_deps

# A catkin workspace under build_ws/ (git-ignored) whose src/ links this repository.
build: deps
	@mkdir -p $(WS)/src test-results && touch $(WS)/CATKIN_IGNORE
	@# The package dir holds one link per top-level entry of the repository, not a link to
	@# the repository itself: roslaunch and rospack walk package dirs following links, and a
	@# link to the repo would reach build_ws/ again, without end.
	@[ ! -L $(WS)/src/ar_markers_correction ] || rm $(WS)/src/ar_markers_correction
	@mkdir -p $(WS)/src/ar_markers_correction
	@for f in $$(ls -A $(CURDIR)); do case $$f in build_ws|.git) ;; \
	    *) ln -sfn $(CURDIR)/$$f $(WS)/src/ar_markers_correction/$$f ;; esac; done
	@find -L $(WS)/src/ar_markers_correction -maxdepth 1 -type l -delete 2>/dev/null || true
	@cd $(WS) && catkin_make -DPYTHON_EXECUTABLE=$(PY) -DCATKIN_ENABLE_TESTING=ON \
	    > $(WS)/catkin_make.log 2>&1 || { tail -40 $(WS)/catkin_make.log; exit 1; }
	@echo "build: workspace $(WS) ready (source $(SETUP))"

test: build
	@.ci/test_all

unit: build
	@.ci/test_all unit

lint: build
	@.ci/test_all lint

compat: build
	@.ci/test_all compat

launch-check: build
	@.ci/test_all launch

rostest: build
	@.ci/test_all rostest

demo: build
	@source $(SETUP) && $(PY) scripts/demo

bench: build
	@$(PY) bench/ekf_scaling

clean:
	rm -rf $(WS) test-results artifacts
