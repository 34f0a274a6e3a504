# Named postures [deg] (one source; the MJCF keyframes are generated from this file).
# P1-P4: experiment 2 of the paper (section 6.1.2). home: all zero (arm straight up).
postures_deg:
  home: [0, 0, 0, 0, 0, 0, 0]
  P1: [0, -30, 0, -60, 0, -90, 0]
  P2: [30, -60, 30, -60, 30, -60, 60]
  P3: [0, -90, 0, 0, 0, 0, 0]
  P4: [60, -60, 30, -90, -45, -40, -60]
