# sclera recorded eye
kind: posterior
description: "synthetic posterior pig eye, seed 21"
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
        ilm: {geometric: truth/ilm_geometric.nrrd, image: truth/ilm_image.nrrd}
        rpe: {geometric: truth/rpe_geometric.nrrd, image: truth/rpe_image.nrrd}
