image: map.pgm
mode: trinary
resolution: 0.3
origin: [-87.521187, -89.986786, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
