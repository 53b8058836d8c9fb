# Lens extraction on the shipped deep recorded anterior eye (the lens' back and the limbus in the
# scan): the I/A tip sweeps the lens inside the capsulorhexis in layers from anterior to
# posterior, through a clear-corneal incision. From the limbus the sleeve over the iris leaves
# only a few per cent of this deep lens within the tool's reach; the plan sweeps that part.
#
# Every quantity carries its unit; paths are relative to this file. README "Task file" lists
# every field, its range and its default.
procedure: lens_extraction
eye: ../eyes/anterior_deep
robot: ../robots/iriss2.yaml
arm: left
calibration: nominal            # or a calibration file from `sclera calibrate --out`
tool: ../tools/ia_handpiece.yaml
incision:
  site: limbus
  azimuth: 180 deg              # about the optical axis, from +x_M toward +y_M
  from_limbus: 1.5 mm           # inside the limbus, in clear cornea (the steepest the field allows)
margins:
  capsule: 0.2 mm               # the posterior capsule
  iris: 0.2 mm
  cornea: 0.2 mm                # its endothelium
speeds:
  approach: 1 mm/s
  work: 0.5 mm/s                # along the sweep
  retract: 1 mm/s
planner:
  name: RRTConnect
  time_budget: 1 s
  rcm_bound: 0.1 mm
  seed: 1
lens_extraction:
  capsulorhexis_radius: 2.5 mm
  pattern: spiral               # spiral | raster
  layer_thickness: 0.5 mm
  track_spacing: 1 mm
  aspiration: {idle: 0 mL/min, sweep: 25 mL/min}
