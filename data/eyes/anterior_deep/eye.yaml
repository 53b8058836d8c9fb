# sclera recorded eye
kind: anterior
description: "synthetic deep anterior pig eye, seed 3, 128x32x768 over 14 x 14 x 13.5 mm (the lens' back and the limbus in the scan), no tool"
scanner:
  model: "Telesto-class (synthetic)"
  axial_resolution: 9.2 um
  lateral_resolution: 25 um
media:
  depth: geometric
  refraction: none
  group_index: {air: 1, cornea: 1.376, aqueous: 1.336, lens: 1.42, vitreous: 1.336, retina: 1.38, iris: 1.4, choroid: 1.4}
volumes:
  - file: volume.nrrd
    time: 0 s
    truth:
      surfaces:
        cornea_anterior: {geometric: truth/cornea_anterior_geometric.nrrd, image: truth/cornea_anterior_image.nrrd}
        cornea_posterior: {geometric: truth/cornea_posterior_geometric.nrrd, image: truth/cornea_posterior_image.nrrd}
        iris_anterior: {geometric: truth/iris_anterior_geometric.nrrd, image: truth/iris_anterior_image.nrrd}
        iris_posterior: {geometric: truth/iris_posterior_geometric.nrrd, image: truth/iris_posterior_image.nrrd}
        lens_anterior: {geometric: truth/lens_anterior_geometric.nrrd, image: truth/lens_anterior_image.nrrd}
        lens_posterior: {geometric: truth/lens_posterior_geometric.nrrd, image: truth/lens_posterior_image.nrrd}
