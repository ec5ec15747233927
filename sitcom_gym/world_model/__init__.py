"""sitcom_gym.world_model"""
