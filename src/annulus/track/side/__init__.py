"""The side cameras' readers: the model's dark silhouette against the lit wall, per frame, to
the c.g.'s position in B and the speed at the camera's station (`silhouette`), and the
picture's gate weave read from the wall's texture (`weave`)."""
