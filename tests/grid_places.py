"""The places the map-grid tests run at (issue 23, section 6: the equator, the antimeridian,
84 N and a UTM zone's edge), and the misalignment and lever arm of their surveys."""

MIS = (0.9908, 5.6575, 1.9697)
LEVER = (3.5, -2.0, -7.0)

#: (name, EPSG, latitude, longitude): the equator, across the antimeridian (also a UTM
#: zone's edge), 84.5 N in polar stereographic (k 0.972), and a UTM zone's edge (k about 1.0008).
PLACES = [("equator", 32631, 0.0, 3.0),
          ("antimeridian", 32760, -10.0, 179.995),
          ("84N", 3413, 84.5, 10.0),
          ("zone edge", 32651, 22.5, 120.03)]
