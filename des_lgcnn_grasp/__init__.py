"""des_lgcnn_grasp package."""
