# 48-gauge nano-cannula (MedOne Surgical), the instrument of the reference paper's ex-vivo
# subretinal injections: a fine polyimide tip carried by a 25-gauge stainless tube.
#
# Tool frame T (every tool file): origin at the tip, the distal end of the tool's centerline
# (what OCT tool localization reports); +z_T along the tool axis from the shaft toward the tip,
# so the instrument lies at z_T <= 0; x_T is the roll reference (theta4 = 0). Nothing may reach
# more than 1 mm distal of the tip (jaws, a rounded cap or a bevel may reach a little beyond).
#
# Format (every tool file). Every length carries its unit; directions are plain numbers (they
# are normalized). The loader rejects unknown fields, missing fields, missing or wrong units
# and impossible values, naming file, line and field.
#   name, description   text
#   shaft               {radius, length}: the straight tube that ends at the tip, what OCT
#                       localization fits; it runs from z_T = -length to 0 and becomes the
#                       part named "shaft" (no other part may take that name)
#   parts               list (may be []) of {name, shape, ...} in T, points as [x, y, z]:
#                         cylinder: from, to (axis end points), radius
#                         cone:     from, to, radius (at from), radius_to (at to); >= 0, not both 0
#                         sphere:   center, radius
#                         box:      center, size (full extents along x_T, y_T, z_T)
#   function            {kind: none | inject | grip | cut | aspirate, travel: d5 stroke (>= 0),
#                        note: optional text on how the function is driven}
#   bevel               optional {angle: between the bevel face and the axis, in (0, 90) deg,
#                        opening: normal of the bevel face, out of the lumen}
#   aspiration_port     optional {position, direction (where the port faces), diameter}
#
# Sources and status: the paper names the instrument, not its dimensions. Every number below is
# NOMINAL, to be confirmed against the instrument in use (e.g. measured under a microscope or
# with the OCT) before it is trusted for clearance margins:
#   - the carrier tube: 25 G, nominal OD 0.514 mm from the standard needle-gauge table;
#   - the tip: "48 G" has no entry in the usual gauge tables (they end near 34 G, OD 0.165 mm);
#     the 40 um OD and 2 mm free length are our estimate for such a nano tip (no vendor figure);
#   - the glue collar where the tip leaves the tube, the bevel angle and the tube length
#     (about 32 mm beyond the hub, typical of vitreoretinal cannulas) are our estimates.

name: nanocannula_48g
description: "48 G nano-cannula (MedOne Surgical) for subretinal injection; nominal dimensions"
shaft: {radius: 0.02 mm, length: 2 mm}   # polyimide tip, OD 0.04 mm (estimate, see above)
parts:
  # Glue collar tapering from the 25 G tube down onto the polyimide tip.
  - {name: collar, shape: cone, from: [0 mm, 0 mm, -3 mm], to: [0 mm, 0 mm, -2 mm],
     radius: 0.257 mm, radius_to: 0.05 mm}
  # 25 G stainless carrier tube, OD 0.514 mm (gauge table), from the hub to the collar.
  - {name: body, shape: cylinder, from: [0 mm, 0 mm, -32 mm], to: [0 mm, 0 mm, -3 mm],
     radius: 0.257 mm}
# d5 pushes the plunger of the syringe on the tool holder; the usable stroke depends on the
# holder and syringe mounted (nominal).
function: {kind: inject, travel: 5 mm, note: "d5 lead screw drives the syringe plunger"}
# Bevelled tip, face opening toward +x_T at theta4 = 0 (nominal angle).
bevel: {angle: 30 deg, opening: [1, 0, 0]}
