"""The top cameras' readers: one frame of the model's base (annulus, light, roll fiducial) to
its image measurement (`frame.measure_frame`), and a clip's measurements to the body's
attitude in B (`geometry`). `artificial` draws test images of known geometry."""
