"""Vehicle files of other tools turned into commented hevstudy study files (docs/import.md)."""
