# Subretinal injection on the shipped recorded posterior eye (no instrument in it): a bleb under
# the retina at a point of the en-face view, approached from a pars plana incision on the nasal
# side. `scripts/sclera` plans it (a dry run): `sclera plan data/tasks/subretinal_injection.yaml`.
#
# Every quantity carries its unit; paths are relative to this file. README "Task file" lists
# every field, its range and its default.
procedure: subretinal_injection
eye: ../eyes/posterior
robot: ../robots/iriss2.yaml
arm: right
calibration: nominal            # or a calibration file from `sclera calibrate --out`
tool: ../tools/nanocannula_48g.yaml
incision:
  site: pars_plana
  azimuth: 180 deg              # about the optical axis, from +x_M toward +y_M
  from_limbus: 3.5 mm
margins:
  lens: 0.5 mm
  retina: 0.05 mm
speeds:
  approach: 1 mm/s
  work: 20 um/s                 # the near field's 1 µm steps
  retract: 1 mm/s
planner:
  name: RRTConnect
  time_budget: 1 s
  rcm_bound: 0.1 mm
  seed: 1
subretinal_injection:
  target: {en_face: [0.2 mm, -0.1 mm]}
  depth: {above_rpe: 10 um}     # just above the RPE, in the subretinal space
  pre_injection_height: 1 mm    # the far field ends this far above the ILM, on the tool axis
  step: 1 um
  injection: {stroke: 0.2 mm, speed: 0.05 mm/s, hold: 10 s}
