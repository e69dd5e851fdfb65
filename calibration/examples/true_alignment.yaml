# coupled_ik glove-to-hand alignment: T_palm_glove = pose of glove_base in palm_link (4x4, metres)
format: coupled_ik/alignment
version: 1
parent: palm_link
child: glove_base
T_palm_glove:
- [0.9969563611936847, -0.07148292419491312, -0.03111599948566541, 0.001]
- [0.06971397998507722, 0.996069513301943, -0.054639597958538275, 0.0115]
- [0.03489949670250097, 0.05230407459247084, 0.9980211966240685, 0.03949999999999999]
- [0.0, 0.0, 0.0, 1.0]
