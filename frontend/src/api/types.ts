// Names for the generated schema types the pages use (generated in schema.d.ts; never written by hand).
import type { Schemas } from "./client";

export type ParticipantState = Schemas["ParticipantStatePublic"];
export type Page = ParticipantState["pages"][number];
export type ConsentPage = Schemas["ConsentPagePublic"];
export type InstructionsPage = Schemas["InstructionsPagePublic"];
export type ScreeningPage = Schemas["ScreeningPagePublic"];
export type ScreenedOut = Schemas["ScreenedOutPublic"];
export type SurveyPage = Schemas["SurveyPagePublic"];
export type EpisodePage = Schemas["EpisodePagePublic"];
export type CompletePage = Schemas["CompletePagePublic"];
export type SurveyItem = SurveyPage["items"][number];
export type LikertItem = Schemas["LikertItem"];
export type ChoiceItem = Schemas["ChoiceItem"];
export type NumberItem = Schemas["NumberItem"];
export type TextItem = Schemas["TextItem"];
export type Answers = Schemas["SurveyCreate"]["answers"];
export type AnswerValue = Answers[string];
export type EntryRequest = Schemas["EntryCreate"];
export type Episode = Schemas["EpisodePublic"];
export type StudyPublic = Schemas["StudyPublic"];
export type Completion = Schemas["CompletionPublic"];
export type ClientEvent = Schemas["ClientEventCreate"];
