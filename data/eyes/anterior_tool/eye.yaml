# sclera recorded eye
kind: anterior
description: "synthetic anterior pig eye, seed 12, optical-path depth and corneal refraction, with a tool"
scanner:
  model: "Telesto-class (synthetic)"
  axial_resolution: 9.2 um
  lateral_resolution: 25 um
media:
  depth: optical_path
  refraction: corneal
  group_index: {air: 1, cornea: 1.376, aqueous: 1.336, lens: 1.42, vitreous: 1.336, retina: 1.38}
volumes:
  - file: volume.nrrd
    time: 0 s
    truth:
      tool: {tip: [-2.9935836311392765 mm, 2.6178545976364496 mm, 3.6882190273522415 mm], axis: [-0.31590260810515458, -0.8043556221935273, 0.50320728853825702], shaft_diameter: 0.54745294923904997 mm}
      surfaces:
        cornea_anterior: {geometric: truth/cornea_anterior_geometric.nrrd, image: truth/cornea_anterior_image.nrrd}
        cornea_posterior: {geometric: truth/cornea_posterior_geometric.nrrd, image: truth/cornea_posterior_image.nrrd}
        iris_anterior: {geometric: truth/iris_anterior_geometric.nrrd, image: truth/iris_anterior_image.nrrd}
        iris_posterior: {geometric: truth/iris_posterior_geometric.nrrd, image: truth/iris_posterior_image.nrrd}
        lens_anterior: {geometric: truth/lens_anterior_geometric.nrrd, image: truth/lens_anterior_image.nrrd}
        lens_posterior: {geometric: truth/lens_posterior_geometric.nrrd, image: truth/lens_posterior_image.nrrd}
