# Vitreoretinal micro-forceps (e.g. for ILM peeling), one of the four instruments of the
# reference paper's tool-exchange and repeatability tests: two jaws at the end of a 23-gauge
# tube; d5 advances the tube over the jaws to close them.
#
# Tool frame T and file format: see the comment at the top of nanocannula_48g.yaml.
# Here the tip (origin) is the end of the 23 G tube, which OCT localization fits; the closed
# jaws reach 0.7 mm beyond it.
#
# Sources and status: the paper names the instrument type only. Every number below is NOMINAL,
# to be confirmed against the instrument in use:
#   - the tube: 23 G, nominal OD 0.641 mm from the standard needle-gauge table; length about
#     32 mm beyond the hub, typical of vitreoretinal instruments (estimate);
#   - the jaws (shown closed): boxes sized as our estimate of typical micro-forceps jaws;
#   - the d5 stroke: our estimate.

name: forceps
description: "23 G vitreoretinal micro-forceps, jaws closed; nominal dimensions"
shaft: {radius: 0.3205 mm, length: 32 mm}   # 23 G tube, OD 0.641 mm (gauge table)
parts:
  # jaw_left sits at +x_T (on the left when looking from the shaft toward the tip with y_T up),
  # jaw_right at -x_T; closed, they meet on the axis. Each runs from 0.3 mm inside the tube to
  # 0.7 mm beyond its end.
  - {name: jaw_left, shape: box, center: [0.07 mm, 0 mm, 0.2 mm], size: [0.14 mm, 0.3 mm, 1 mm]}
  - {name: jaw_right, shape: box, center: [-0.07 mm, 0 mm, 0.2 mm], size: [0.14 mm, 0.3 mm, 1 mm]}
function: {kind: grip, travel: 1 mm, note: "d5 lead screw advances the tube over the jaws"}
