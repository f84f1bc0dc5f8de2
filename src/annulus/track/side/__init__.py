"""The side cameras' readers: the model's dark silhouette against the lit wall, per frame, to
the c.g.'s position in B and the speed at the camera's station (`silhouette`), carried back
through the picture's gate weave read from the wall's texture (`annulus.track.weave`,
texture "wall")."""
