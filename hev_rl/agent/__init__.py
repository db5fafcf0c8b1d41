"""The agent, from scratch in PyTorch: DDPG, its networks, exploration noise, replay buffers."""
