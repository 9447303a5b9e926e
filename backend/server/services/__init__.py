"""What the routes do, one module per concern; routes stay thin and every write commits here."""
