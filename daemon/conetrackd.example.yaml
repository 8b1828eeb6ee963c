# conetrackd configuration (YAML). Every key is optional; the values below are
# the defaults, and this file describes the same simulated six-camera rig as
# the embedded default (conetrackd with no --config). Unknown keys are errors.
# Lengths in metres, angles in radians, image quantities in pixels (_px),
# sizes in MiB (_mb), times in seconds (_s) unless the key says otherwise.

rig:
  # Rig calibration file (calib/ rig format). Empty: the simulated rig's own
  # six cameras (a ring around the capture volume). Required for real cameras.
  calibration: ""
  # The simulated rig (used when every camera is `synthetic`, or no camera is listed).
  simulation:
    num_cameras: 6        # cameras in the ring, 1..32
    width: 800            # image size, pixels
    height: 600
    motion: builtin       # "builtin" (a walk) or a BVH file (CMU or common naming), retargeted onto body_model
    noise_sigma: 2.0      # grey-level Gaussian noise added to the images
    empty_frames: 10      # empty-scene frames shown before the subject enters
    seed: 1               # noise seed (identical runs for identical seeds)
  # Real cameras, one entry per camera, in the calibration file's order.
  # driver: synthetic | aravis (GigE/USB3 Vision) | dc1394 (FireWire) | video (file)
  # id: the device id (Aravis device id, dc1394 GUID) or the video file.
  # settings: driver settings passed as strings (exposure_us, gain_db, ...; video: paced, loop).
  # background: video driver only, every camera or none: a video / image / image sequence of the empty
  #   scene, learnt as the background instead of the first frame sets (recordings that show the subject
  #   from their first frame; daemon/README.md "Recorded videos as cameras").
  cameras: []
  #  - name: cam0
  #    driver: aravis
  #    id: "Basler-21234567"
  #    settings: {exposure_us: 4000, gain_db: 0, pixel_format: Mono8}
  #  - name: cam1
  #    driver: video
  #    id: /data/take1/cam1/video.avi
  #    background: /data/take1/cam1/background.avi
  #    settings: {paced: false}

trigger:
  mode: software          # software (a timer) | gpio (a libgpiod output line) | free_run
  fps: 30                 # trigger rate, Hz
  gpio_chip: /dev/gpiochip0
  gpio_line: 17
  realtime: true          # pace the simulated rig at fps; false: as fast as the pipeline goes

silhouette:
  method: statistical     # statistical (per-pixel mean/sigma) | mog2 (OpenCV MOG2, for comparison)
  background_frames: 10   # empty-scene frames learnt at start-up or on `relearn`
  threshold_sigma: 3.0    # foreground when |I - mean| > threshold_sigma * sigma
  min_sigma: 3.0          # floor of the per-pixel sigma, grey levels
  shadow_tolerance: true  # darker pixels with the background's texture are shadow, not body
  shadow_ratio_low: 0.45  # darkest shadow: I/mean >= this (and texture kept) is background
  highlight_ratio_max: 1.3  # brightest highlight: I/mean <= this (and texture kept) is background
  open_px: 1              # morphological opening radius (removes specks)
  close_px: 0             # morphological closing radius; 0 keeps the narrow gaps between legs and
                          # under arms that the fit needs (2 cost 19 vs 5.5 LM iterations on the
                          # simulated rig, daemon/README.md); real cameras may want 1
  roi_margin_px: 40       # outline + distance transform only inside the predicted body's box plus this margin

body_model:
  file: ""                # tracker/ body model file; empty: the built-in default adult
  height_m: 0             # scale the model to this standing height; 0: the model's own

tracker:
  max_iterations: 20      # Levenberg-Marquardt iterations per frame set
  sliding_term: true      # the sliding term of section 5 (switchable for measurements)
  lost_rms_px: 4.0        # a fit with a larger RMS has status "lost" (the tracker then re-initialises)
  coverage_lost_fraction: 0.05  # a fit leaving more of the observed foreground unexplained is lost too; 0: off
  reverse_weight: 1       # weight of the reverse term (observed outline no predicted contour explains pulls the
                          # model, tracker/reverse_term.h; ~1.5x the tracker's cost); 0: off
  rematch_px: 0.5         # re-match it (and the visibility test) after any LM step moving the fit more than
                          # this RMS (px), beyond the 2 updates per set: far starts keep fresh matches; 0: off
  coverage_hull_l: 1      # also flag a fit whose unexplained foreground is a solid of more than this many litres
                          # seen by every camera (a folded arm; tracker/unexplained_hull.h); 0: off
  twist_soft_limit: 1000  # soft limits on the twists: 1/2 w e^2 (px^2/rad^2) in the outer fifth of their range,
                          # so a forearm + hand does not slide into the half-turn mirror image, with the
                          # twist / limit re-fits from 0 that come with it (tracker/README.md); 0: all off
  init_small_twist: true  # initialisation: re-fit each forearm from its mirrored twist branch and from twist 0,
                          # keep the smaller twist among equally good fits (+100-150 ms); false: off
  rest_model_scales: true # the body model file's per-DOF `rest` factors scale the pull towards the zero pose
                          # (the default model eases the hands' and spine's swings); false: the same for all DOFs
  coverage_recovery: true # re-fit limbs / re-initialise on such a frame (0.1-1.5 s); false: only flag it
  rms_jump_recovery: 0    # also on a fit whose RMS jumps above this factor x the running RMS (>= 1; e.g. 2.5: a
                          # fast arm stretch the prediction misses), inline: needs async_recovery: false (below);
                          # 0: off (measured neutral, tracker/BENCHMARKS.md, daemon/README.md)
  second_start: 1.1       # a fit from the constant-velocity prediction ending above this factor x the running RMS
                          # is fitted again from the previous pose, the lower RMS kept (>= 1); 0: off
  roll_flip: 5            # on a fit ending above 1.1 x the running RMS, a nearly straight arm is also fitted from
                          # its half-turn flip about the upper arm's bone (elbow bend <= 5 deg), and an arm or leg from
                          # itself turned by +-45 deg about its bone (bend <= 20 deg), the lower RMS kept, at most once
                          # per this many sets per limb; 0: off
  async_recovery: true    # run that recovery off the tracking thread, re-track the sets tracked meanwhile
                          # (catch-up) and hand the pose over when it explains more; false: inline (stalls)
  async_reinitialise: false  # with async_recovery: re-initialise after a loss in the worker too (sets published
                          # lost until it hands over); false: inline on the lost set, the tracker backlog bridges it
  recovery_buffer: 90     # frame sets kept for the catch-up (masks: 2.9 MB per set at 6 x 800x600, 260 MB);
                          # a recovery still running when they are full is abandoned (status.recovery)
  init: silhouettes       # how a track starts: silhouettes (automatic initialisation) |
                          # ground_truth (simulated rig only: from the true pose; tests, benchmarks)

pipeline:
  queue_depth: 1          # frame sets held between two stages; when full the oldest is dropped
                          # (1: each stage takes the newest set, so latency stays bounded)
  silhouette_threads: 2   # threads of the silhouette stage (cameras in parallel)
  tracker_backlog: 90     # frame sets waiting for the tracker (at least queue_depth): the sets that arrive
                          # during the start-up initialisation (1.2-2.2 s) or a re-initialisation are tracked
                          # afterwards instead of dropped; beyond it the oldest is dropped (masks only:
                          # 2.9 MB per set at 6 x 800x600, 90 sets = 3 s at 30 fps = 260 MB)
  silhouette_backlog: 8   # frame sets waiting for the silhouette stage (grey images, 2.9 MB per set):
                          # absorbs moments of busy cores; beyond it the oldest is dropped

outputs:
  tcp:                    # the pose stream (daemon/README.md, "Pose stream protocol")
    enabled: true
    bind: 127.0.0.1       # 0.0.0.0 to serve the network (no authentication!)
    port: 7400            # 0: an ephemeral port, printed at start and in `status`
    client_queue: 256     # messages queued per client; beyond, that client's messages are dropped
  control:                # the control API (daemon/README.md, "Control API")
    socket: ""            # empty: $RUNTIME_DIRECTORY/control.sock, $XDG_RUNTIME_DIR/conetrackd.sock, /tmp/conetrackd-UID.sock
    mode: "0660"          # file mode of the socket (octal)
  pose_files:             # written per recording session
    tsv: true             # poses.tsv: one line per frame set, tab-separated, with a header
    bvh: true             # poses.bvh: Blender / MotionBuilder import
    directory: ""         # empty: inside the session directory

recording:
  directory: ""           # empty: $STATE_DIRECTORY/sessions (systemd) or ./conetrack-sessions
  chunk_frames: 15        # frame sets per checksummed chunk (daemon/RECORDING.md)
  fsync: false            # fdatasync every chunk
  min_free_mb: 512        # stop recording (tracking goes on) below this much free space
  auto_start: ""          # non-empty: start a recording with this name at start-up
  queue_depth: 64         # frame sets buffered for the writer; beyond, recording drops (counted)

watchdog_s: 0             # informational; systemd's WatchdogSec / WATCHDOG_USEC is what counts
