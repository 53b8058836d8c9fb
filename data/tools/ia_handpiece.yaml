# Irrigation/aspiration (I/A) handpiece 92-IA21 (Millennium Surgical), the instrument the
# reference paper used to measure its OCT tool-localization error: a metal aspiration tip with a
# rounded, closed end and a side aspiration port, inside a soft irrigation sleeve that stops
# short of the tip.
#
# Tool frame T and file format: see the comment at the top of nanocannula_48g.yaml.
# Here the tip (origin) is the end of the cylindrical metal tip, which OCT localization fits (the
# non-cylindrical cap is discarded by it); the hemispherical cap reaches one radius beyond.
#
# Sources and status: the paper names the handpiece, not the dimensions of its tip. Every number
# below is NOMINAL, to be confirmed against the instrument in use:
#   - the aspiration port: about 0.3 mm, the usual size of I/A tips;
#   - the metal tip's OD 0.9 mm (about 20 G, 0.908 mm in the gauge table), the sleeve's OD and
#     where it ends, and the lengths (about 32 mm beyond the hub) are our estimates of a
#     typical coaxial I/A tip; they are not read from the catalogue number.

name: ia_handpiece
description: "I/A handpiece 92-IA21 (Millennium Surgical): metal tip with side port, sleeve; nominal"
shaft: {radius: 0.45 mm, length: 32 mm}   # metal aspiration tip, OD 0.9 mm (estimate)
parts:
  - {name: tip_cap, shape: sphere, center: [0 mm, 0 mm, 0 mm], radius: 0.45 mm}  # closed, rounded
  # Irrigation sleeve, OD 1.6 mm, over the metal tip; its end tapers onto the tip 1.2 mm behind
  # the origin.
  - {name: sleeve, shape: cylinder, from: [0 mm, 0 mm, -30 mm], to: [0 mm, 0 mm, -2 mm],
     radius: 0.8 mm}
  - {name: sleeve_end, shape: cone, from: [0 mm, 0 mm, -2 mm], to: [0 mm, 0 mm, -1.2 mm],
     radius: 0.8 mm, radius_to: 0.5 mm}
# Aspiration is driven by the console's pump, not by d5.
function: {kind: aspirate, travel: 0 mm, note: "aspiration by the console's pump; d5 unused"}
# Side port facing +x_T at theta4 = 0, its centre 0.35 mm behind the end of the tip's cylinder.
aspiration_port: {position: [0.45 mm, 0 mm, -0.35 mm], direction: [1, 0, 0], diameter: 0.3 mm}
