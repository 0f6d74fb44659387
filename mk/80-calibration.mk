## calibrate-vuno  calibrate the motors of the virtual UNO end to end -> out/calibration (plots, TOML, calibrate.txt)
.PHONY: calibrate-vuno
calibrate-vuno: setup vuno firmware
	@mkdir -p out/calibration
	set -o pipefail; $(PY) -m curlnav calibrate --vuno --quiet --force --out out/calibration | tee out/calibration/calibrate.txt
