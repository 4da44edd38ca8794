# Deployment example: AeroBelief on a companion computer (Raspberry Pi 5 / Jetson class) wired to a
# PX4 autopilot's TELEM2 port, with four cameras, a vision-language model served on the ground or on
# the companion, and an MQTT broker for the ground station.
#
#   aerobelief doctor --mission mission_configs/companion_px4.yaml    # link, cameras, model, broker
#   aerobelief fly --mission mission_configs/companion_px4.yaml       # see README: not flyable yet
#
# The four OpenCV sources give RGB only. The execution backbone needs metric depth for its collision
# check and stop verification, so `aerobelief fly` refuses this camera set for now (it says so and
# exits); `aerobelief doctor` checks that the cameras open and deliver frames.
name: companion-px4
method:
  variant: aerobelief
  search_half_extent_m: 50.0     # the fence uploaded to PX4 before arming is this box around the start
actions:
  max_actions: 150
cameras:
  hfov_deg: 90.0                 # the lenses' horizontal field of view (keep method.planner.camera_fov_deg equal)
  rgb_size: [512, 512]
perception:
  backend: openai
  endpoint: http://192.168.8.10:8000/v1    # vllm serve Qwen/Qwen3-VL-8B-Instruct --port 8000 ...
  model: Qwen/Qwen3-VL-8B-Instruct
  timeout_s: 20.0
planner: structured
extra:
  flight:
    vehicle:
      connection_url: serial:///dev/ttyACM0:921600    # PX4 TELEM2 (MAV_1_CONFIG = TELEM 2, 921600 baud)
      connect_timeout_s: 30.0
    takeoff_altitude_m: 10.0     # above home
    start_yaw_deg: null          # keep the heading the vehicle has after take-off
    agl_source: vehicle          # no depth cameras: a downward rangefinder (else the height above home)
  cameras:
    source: opencv
    opencv:
      # GStreamer pipelines need an OpenCV built with GStreamer (Debian's python3-opencv; the PyPI
      # wheels have none). With the wheels, use api: v4l2 and device paths (/dev/video0, ...) instead.
      api: gstreamer
      read_timeout_s: 2.0
      views:                     # one camera per view, gimbal-stabilised (level, nose-relative yaw only)
        front: "v4l2src device=/dev/video0 ! video/x-raw,width=1280,height=720,framerate=10/1 ! videoconvert ! video/x-raw,format=BGR ! appsink drop=true max-buffers=1"
        left: "v4l2src device=/dev/video2 ! video/x-raw,width=1280,height=720,framerate=10/1 ! videoconvert ! video/x-raw,format=BGR ! appsink drop=true max-buffers=1"
        right: "v4l2src device=/dev/video4 ! video/x-raw,width=1280,height=720,framerate=10/1 ! videoconvert ! video/x-raw,format=BGR ! appsink drop=true max-buffers=1"
        down: "v4l2src device=/dev/video6 ! video/x-raw,width=1280,height=720,framerate=10/1 ! videoconvert ! video/x-raw,format=BGR ! appsink drop=true max-buffers=1"
  telemetry:
    broker_url: "mqtts://uav1@gcs.local:8883?vehicle_id=uav1&ca=/etc/aerobelief/ca.pem"
    commands:
      key_file: /etc/aerobelief/command.key    # 32 random bytes as hex, shared with the ground station
    flight_log_fsync: true
