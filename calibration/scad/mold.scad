// Mold for the sensor calibration: holds one glove joint (F, between the top bar and the
// rod, or T, between the rod and the fingertip mount) at a known angle while its raw
// sensor value is recorded (`coupled-ik calibrate sensors`, calibration/README.md).
//
// One parameter that matters: `angle` (degrees), the joint angle the mold imposes, i.e. the
// angle between the two links' axes (0 = the links in line). Print one mold per angle of the
// set in coupled_ik.calibration.protocols.DEFAULT_MOLDS_DEG (F: 40..140, T: -60..80 deg; a
// negative angle is the same mold turned over). The angle is engraved on the mold.
//
//   openscad -D angle=60 -o mold_60.stl mold.scad
//
// Units: mm and degrees (OpenSCAD's). Measure your bars and set the channel sizes: the links
// must sit in the channels without play, or the mold angle is not the joint angle.

angle = 60;            // imposed joint angle, degrees (the one calibration parameter)
link_width = 6.2;      // width of the top bar / rod the channel takes, mm (plus 0.2 clearance)
link_height = 4.2;     // height of the bar / rod, mm
arm_length = 45;       // length of each channel from the joint axis, mm
wall = 2.4;            // wall thickness around the channels, mm
axis_clearance = 9;    // diameter of the cut-out around the joint (potentiometer body), mm
label = true;          // engrave the angle

module channel_arm(length) {
    // a U channel along +x starting at the joint axis, open at the top (+z)
    difference() {
        translate([0, -(link_width / 2 + wall), 0])
            cube([length, link_width + 2 * wall, link_height + wall]);
        translate([-1, -link_width / 2, wall])
            cube([length + 2, link_width, link_height + 1]);
    }
}

module mold(a) {
    a_abs = abs(a);
    difference() {
        union() {
            channel_arm(arm_length);
            rotate([0, 0, 180 - a_abs]) channel_arm(arm_length);
            // hub joining the arms at the joint axis
            cylinder(d = link_width + 2 * wall + 4, h = link_height + wall, $fn = 64);
        }
        // room for the joint (potentiometer) so the links, not the joint, touch the mold
        translate([0, 0, wall]) cylinder(d = axis_clearance, h = link_height + 1, $fn = 48);
        if (label)
            translate([arm_length * 0.55, 0, -0.01])
                mirror([0, 1, 0]) linear_extrude(0.6)
                    text(str(a, "°"), size = 4, halign = "center", valign = "center");
    }
}

mold(angle);
