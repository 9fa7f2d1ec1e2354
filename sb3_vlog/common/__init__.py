"""Parts shared by every sb3_vlog algorithm: the observation contract, latent layer, encoders, buffers, masks."""
