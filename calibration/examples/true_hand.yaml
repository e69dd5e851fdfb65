# coupled_ik hand profile (SI units: m, rad)
name: example_hand
side: right
units: SI (m, rad)
digits:
  thumb:
    origin: [0.02475, -0.0125, 0.0125]
    rpy: [0.0, 0.624, 0.0]
    proximal: 0.056316
    middle: 0.0395512
    distal: 0.033280000000000004
    tip_offset_xy: [0.005200000000000001, 0.0]
  index:
    origin: [0.02175, -0.002, 0.099]
    rpy: [0.0, 0.0, 0.0]
    proximal: 0.04968
    middle: 0.029160000000000002
    distal: 0.02808
    tip_offset_xy: [0.0, 0.002916]
  middle:
    origin: [-0.002, 0.0015, 0.0955]
    rpy: [0.0, 0.0, 0.0]
    proximal: 0.047025
    middle: 0.03135
    distal: 0.026125
    tip_offset_xy: [0.0, 0.002565]
  ring:
    origin: [-0.02225, 0.001, 0.09]
    rpy: [0.0, 0.0, 0.0]
    proximal: 0.048
    middle: 0.033
    distal: 0.027
    tip_offset_xy: [0.0, 0.0027]
  little:
    origin: [-0.04175, -0.003, 0.079]
    rpy: [0.0, 0.0, 0.0]
    proximal: 0.041440000000000005
    middle: 0.02408
    distal: 0.027440000000000003
    tip_offset_xy: [0.0, 0.0030240000000000006]
limits:
  thumb_abduction_joint: [-0.5410520681182421, 1.0681415022205298]
  thumb_proximal_joint: [-0.46984263463687354, 0.45989425790050587]
  thumb_middle_joint: [-0.07679448708775051, 1.0471975511965976]
  thumb_distal_joint: [-0.20943951023931956, 1.53588974175501]
  index_abduction_joint: [-0.3490658503988659, 0.3490658503988659]
  index_proximal_joint: [0.0, 1.5707963267948966]
  index_middle_joint: [0.0, 2.181661564992912]
  index_distal_joint: [0.0, 1.5707963267948966]
  middle_abduction_joint: [-0.3490658503988659, 0.3490658503988659]
  middle_proximal_joint: [0.0, 1.5707963267948966]
  middle_middle_joint: [0.0, 2.181661564992912]
  middle_distal_joint: [0.0, 1.5707963267948966]
  ring_abduction_joint: [-0.3490658503988659, 0.3490658503988659]
  ring_proximal_joint: [0.0, 1.5707963267948966]
  ring_middle_joint: [0.0, 2.181661564992912]
  ring_distal_joint: [0.0, 1.5707963267948966]
  little_abduction_joint: [-0.3490658503988659, 0.3490658503988659]
  little_proximal_joint: [0.0, 1.5707963267948966]
  little_middle_joint: [0.0, 2.181661564992912]
  little_distal_joint: [0.0, 1.5707963267948966]
