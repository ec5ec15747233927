"""sitcom_gym.data"""
