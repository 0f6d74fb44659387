# 87-ros.mk: ROS interop through bags (host/curlnav/ros). The tests run in test-host
# (tests/host/test_ros_bag_replay.py, bags written into pytest's temporary folder) and test-hil
# (tests/hil/test_ros_twin_export.py, the twin run's export round trip).
## ros-bags     the real URG-04LX log as a ROS 1 bag and a ROS 2 bag (MCAP) -> build/ros/
## bag-replay   curlnav bag-replay on build/ros/urg04lx-mines.bag -> out/bag-replay/ (commands, picture, summary)
.PHONY: ros-bags bag-replay
URG_LOG ?= ../shared/data/urg04lx-mines/exp1.dat
ros-bags: setup
	$(PY) tools/urglog_to_bags.py --log $(URG_LOG) --out $(BUILD)/ros
bag-replay: ros-bags
	$(VENV)/bin/curlnav bag-replay $(BUILD)/ros/urg04lx-mines.bag --scan /scan --odom /odom \
		--target 5,0 --out out/bag-replay --force
