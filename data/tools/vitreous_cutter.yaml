# Vitreous cutter (vitrectomy probe), one of the four instruments of the reference paper's
# tool-exchange and repeatability tests: a 25-gauge tube with a closed, rounded end and a side
# port set back from it, behind which an inner tube cuts what the port aspirates.
#
# Tool frame T and file format: see the comment at the top of nanocannula_48g.yaml.
# Here the tip (origin) is the end of the cylindrical tube, which OCT localization fits (the
# non-cylindrical cap is discarded by it); the hemispherical cap reaches one radius beyond.
#
# Sources and status: the paper names the instrument type only. Every number below is NOMINAL,
# to be confirmed against the instrument in use:
#   - the tube: 25 G, nominal OD 0.514 mm from the standard needle-gauge table; length about
#     32 mm beyond the hub, typical of vitreoretinal instruments (estimate);
#   - the port's size and set-back: our estimate of a typical 25 G cutter.

name: vitreous_cutter
description: "25 G vitreous cutter with a side port behind its rounded tip; nominal dimensions"
shaft: {radius: 0.257 mm, length: 32 mm}   # 25 G outer tube, OD 0.514 mm (gauge table)
parts:
  - {name: tip_cap, shape: sphere, center: [0 mm, 0 mm, 0 mm], radius: 0.257 mm}  # closed, rounded
# The cutter is driven by the vitrectomy console (pneumatic), not by d5.
function: {kind: cut, travel: 0 mm, note: "guillotine driven by the vitrectomy console; d5 unused"}
# Side port facing +x_T at theta4 = 0; its centre 0.3 mm behind the end of the tube.
aspiration_port: {position: [0.257 mm, 0 mm, -0.3 mm], direction: [1, 0, 0], diameter: 0.3 mm}
