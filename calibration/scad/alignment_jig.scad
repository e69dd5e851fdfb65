// Alignment jig: a plate the hand lies on, palm down and flat, with a wrist stop and a
// fingertip cup per digit at the fingertip positions of the hand model in the flat posture.
// With the glove on and the fingertips in their cups, the posture is known (all joints 0),
// which is pose "flat hand" of an alignment recording (`coupled-ik calibrate alignment`,
// calibration/README.md); the paper's assisting objects (assisting_object.scad) add bent
// index postures. Several known poses make the alignment well conditioned.
//
//   openscad -o alignment_jig.stl alignment_jig.scad
//
// Units: mm. Positions are (x, z) of the fingertip frames in palm_link (x radial, z from the
// wrist towards the fingertips) of the published model, a right hand of about 190 mm:
//   thumb (101.4, 110.4), index (21.8, 198.0), middle (-2.0, 205.5), ring (-22.2, 198.0),
//   little (-41.8, 162.0). For another hand print them from its profile:
//   python -c "from coupled_ik.models.hand import HandModel as H; \
//     print({d: (T[0,3]*1e3, T[2,3]*1e3) for d, T in H.from_profile('hand.yaml').fingertip_frames(None).items()})"
// For a left hand set mirror = true.

tips = [[101.4, 110.4], [21.8, 198.0], [-2.0, 205.5], [-22.2, 198.0], [-41.8, 162.0]];
wrist_z = -10;          // wrist stop position along z (palm_link origin is near the wrist), mm
mirror_left = false;    // a left hand: mirror across x = 0
plate = 5;              // plate thickness, mm
margin = 25;            // plate margin around the fingertips, mm
cup_d = 18;             // fingertip cup diameter, mm
cup_depth = 3;          // depth of a cup, mm
stop_h = 8;             // height of the fingertip stops and the wrist stop, mm

xs = [for (t = tips) t[0]];
zs = [for (t = tips) t[1]];
x0 = min(xs) - margin; x1 = max(xs) + margin;
z0 = wrist_z - 15; z1 = max(zs) + margin;

module jig() {
    difference() {
        translate([x0, z0, -plate]) cube([x1 - x0, z1 - z0, plate]);
        for (t = tips)
            translate([t[0], t[1], -cup_depth]) cylinder(d = cup_d, h = cup_depth + 1, $fn = 48);
    }
    // fingertip stops: a crescent beyond each cup, so the fingertip end touches it
    for (t = tips)
        translate([t[0], t[1], 0])
            difference() {
                cylinder(d = cup_d + 6, h = stop_h, $fn = 48);
                cylinder(d = cup_d, h = stop_h + 1, $fn = 48);
                translate([-(cup_d + 8) / 2, -(cup_d + 8), -1]) cube([cup_d + 8, cup_d + 8, stop_h + 2]);
            }
    // wrist stop
    translate([x0 + 10, wrist_z - 6, 0]) cube([x1 - x0 - 20, 6, stop_h]);
}

if (mirror_left) mirror([1, 0, 0]) jig(); else jig();
