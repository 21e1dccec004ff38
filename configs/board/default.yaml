# Chessboard on the flange: inner corners (cols along the board x, rows along y).
# 10 x 7 squares: one count even, one odd, so the corner order cannot flip.
type: chessboard
cols: 9
rows: 6
square_m: 0.035
origin_square: auto         # colour of the square outside corner 0: white | black | auto
                            # (the simulator renders auto as white; the measurement decides)
margin_m: 0.02              # white border around the squares
thickness_m: 0.006          # plate thickness (the printed face is the board plane)
texels_per_square: 64       # texture resolution (a multiple of 8)
print_scale: 1.0            # sim: the printed pattern's size over square_m (a printer that
                            # scaled the page); the dataset keeps square_m
