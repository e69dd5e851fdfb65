# coupled_ik glove profile (SI units: m, rad). Default dimensions are a choice, not CAD:
# measure your device (robots/augmented_dexmo/README.md).
name: augmented_dexmo_default
side: left
units: SI (m, rad)
digits:
  thumb:
    base: [0.041196, -0.026, -0.045723]
    base_rpy: [0.0, 0.624, 0.0]
    top_bar: 0.09
    rod: 0.07
    tip: [-0.012, 0.0, 0.016]
    tip_rpy: [0.0, 0.0, 0.0]
  index:
    base: [0.02375, 0.0095, 0.0035]
    base_rpy: [0.0, 0.0, 0.0]
    top_bar: 0.1
    rod: 0.08
    tip: [0.0, -0.012, 0.013]
    tip_rpy: [0.0, 0.0, 0.0]
  middle:
    base: [0.0, 0.013, 0.0]
    base_rpy: [0.0, 0.0, 0.0]
    top_bar: 0.1
    rod: 0.09
    tip: [0.0, -0.012, 0.014]
    tip_rpy: [0.0, 0.0, 0.0]
  ring:
    base: [-0.02025, 0.0125, -0.0055]
    base_rpy: [0.0, 0.0, 0.0]
    top_bar: 0.1
    rod: 0.09
    tip: [0.0, -0.012, 0.013]
    tip_rpy: [0.0, 0.0, 0.0]
  little:
    base: [-0.03975, 0.0085, -0.0165]
    base_rpy: [0.0, 0.0, 0.0]
    top_bar: 0.09
    rod: 0.08
    tip: [0.0, -0.012, 0.012]
    tip_rpy: [0.0, 0.0, 0.0]
limits:
  thumb_rotate_joint: [-0.7853981633974483, 0.7853981633974483]
  thumb_split_joint: [-0.7853981633974483, 1.4835298641951802]
  thumb_bend_joint: [-1.5707963267948966, 1.0471975511965976]
  thumb_f_joint: [0.0, 3.0543261909900767]
  thumb_t_joint: [-2.0943951023931953, 1.5707963267948966]
  index_split_joint: [-0.6981317007977318, 0.6981317007977318]
  index_bend_joint: [-1.0471975511965976, 1.3089969389957472]
  index_f_joint: [0.0, 3.0543261909900767]
  index_t_joint: [-1.7453292519943295, 2.0943951023931953]
  middle_split_joint: [-0.6981317007977318, 0.6981317007977318]
  middle_bend_joint: [-1.0471975511965976, 1.3089969389957472]
  middle_f_joint: [0.0, 3.0543261909900767]
  middle_t_joint: [-1.7453292519943295, 2.0943951023931953]
  ring_split_joint: [-0.6981317007977318, 0.6981317007977318]
  ring_bend_joint: [-1.0471975511965976, 1.3089969389957472]
  ring_f_joint: [0.0, 3.0543261909900767]
  ring_t_joint: [-1.7453292519943295, 2.0943951023931953]
  little_split_joint: [-0.6981317007977318, 0.6981317007977318]
  little_bend_joint: [-1.0471975511965976, 1.3089969389957472]
  little_f_joint: [0.0, 3.0543261909900767]
  little_t_joint: [-1.7453292519943295, 2.0943951023931953]
