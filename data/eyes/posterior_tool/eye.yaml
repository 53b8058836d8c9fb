# sclera recorded eye
kind: posterior
description: "synthetic posterior pig eye, seed 11, with a tool"
scanner:
  model: "Telesto-class (synthetic)"
  axial_resolution: 9.2 um
  lateral_resolution: 25 um
media:
  depth: geometric
  refraction: none
  group_index: {air: 1, cornea: 1.376, aqueous: 1.336, lens: 1.42, vitreous: 1.336, retina: 1.38}
volumes:
  - file: volume.nrrd
    time: 0 s
    truth:
      tool: {tip: [-0.77781649612785964 mm, -1.6673243593282681 mm, 0.45507890623159408 mm], axis: [0.63723581066736745, -0.59126615965951745, 0.49430238725358089], shaft_diameter: 0.25746346992044111 mm}
      surfaces:
        ilm: {geometric: truth/ilm_geometric.nrrd, image: truth/ilm_image.nrrd}
        rpe: {geometric: truth/rpe_geometric.nrrd, image: truth/rpe_image.nrrd}
