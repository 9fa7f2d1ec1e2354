"""Offline Mahjong: datasets from Tenhou logs or self-play, augmentation, and a match arena on pymahjong."""
